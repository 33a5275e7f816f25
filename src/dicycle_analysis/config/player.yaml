# Defaults of the player node.
/**:
  ros__parameters:
    bag_path: ""           # bag folder to replay (required)
    rate: 1.0              # replay speed factor; 0 = as fast as possible [-]
    loop: false            # start again at the end (stamps jump back: estimators reset)
    start_offset: 0.0      # skip this much of the bag's start [s]
    duration: 0.0          # replay this much after start_offset, 0 = to the end [s]
    topics: ""             # comma-separated topics to replay, "" = all
    publish_clock: true    # publish /clock from the bag stamps (unless the bag's own /clock is replayed)
    wait_for_subscribers: 1   # every replayed topic needs this many matched subscribers before the start [count]
    wait_timeout: 30.0     # [s]
