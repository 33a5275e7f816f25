# Defaults of the recorder node.
/**:
  ros__parameters:
    bag_path: ""           # folder of the new bag (required)
    storage: mcap          # "mcap" or "sqlite3"
    topics: ""             # comma-separated topic names, "" = every dicycle topic, both IMUs and /clock
    metadata_json: ""      # JSON object for the bag's custom_data
    flush_period: 1.0      # [s] wall: written data goes to the OS this often (the most a SIGKILL loses)
    wait_topics: ""        # topics that need a matched publisher before /state is subscribed (the start gate counts it)
    best_effort_topics: "" # topics recorded best effort (a real sensor driver); the rest reliably
    wall_clock_stamps: false   # bag timestamps = wall clock at start + sim time (viewers show a date); header stamps stay sim time
