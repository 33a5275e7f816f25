# Defaults of the Foxglove bridge node (dicycle_foxglove/bridge_node.py).
/**:
  ros__parameters:
    host: 127.0.0.1   # WebSocket address: this machine only; 0.0.0.0 opens it to the network
    port: 8765        # Foxglove's default port; 0 = any free port (logged, and written to port_file)
    topics: ""        # comma-separated topics served, "" = every dicycle topic
    port_file: ""     # the bound port is written here once the server listens ("" = nowhere)
