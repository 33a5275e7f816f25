# Defaults of the recorder node.
/**:
  ros__parameters:
    bag_path: ""           # folder of the new bag (required)
    storage: mcap          # "mcap" or "sqlite3"
    topics: ""             # comma-separated topic names, "" = every dicycle topic, both IMUs and /clock
    metadata_json: ""      # JSON object for the bag's custom_data
    flush_period: 1.0      # [s] wall: written data goes to the OS this often (the most a SIGKILL loses)
