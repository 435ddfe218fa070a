# The player (gnc-replay play / node "player"): defaults of every parameter.
# Command-line options and --ros-args -p name:=value override these.
player:
  ros__parameters:
    bags: []                    # bag directories or bare .mcap/.db3 files
    rate: 1.0                   # playback rate (1 = real time)
    clock_hz: 0.0               # publish /clock at this wall rate, Hz (0 = off; --clock = 40)
    clock_topics: []            # publish /clock at the time of each message of these topics
    clock_topics_all: false     # publish /clock at the time of every message
    loop: false                 # play again from the start at the end
    start_offset: 0.0           # s after the bag start
    playback_duration: 0.0      # s of bag time to play (0 = all)
    playback_until_ns: 0        # stop after this bag time, POSIX ns (0 = no limit)
    start_paused: false         # start paused (~/resume, ~/play_next, ~/burst)
    storage: ""                 # storage of bare files the name does not tell: sqlite3 or mcap
    delay: 0.0                  # s to wait before playing
    topics: []                  # play only these topics (empty = all)
    exclude_topics: []          # skip these topics
    services: []                # play only these services' events (empty = all; topics given: none)
    exclude_services: []        # skip these services' events (/name or /name/_service_event)
    regex: ""                   # play only topics matching this regular expression
    exclude_regex: ""           # skip topics matching this regular expression
    remap: []                   # "from:=to" topic remaps (ROS -r remapping works too)
    qos_overrides_path: ""      # YAML of per-topic QoS (see config/qos_overrides.example.yaml)
    qos_depth: 100              # publisher history depth (keep last)
    merge: false                # several bags: merge in time order (default: one after another)
    max: false                  # as fast as downstream acks allow, without loss
    max_in_flight: 64           # --max: unacknowledged messages per topic and acker
    ackers: 1                   # --max: ackers to wait for before playing
    wait_for_ackers: false      # wait for them at a rate too (run --processes -r: no node misses the start)
    ack_topic: "~/ack"          # gnc_msgs/Ack flow-control acks (/player/ack)
    ack_wait_timeout: 10.0      # s to wait for the ackers, then play anyway (warning)
    # --max: an acker holding a window closed this long (s of wall time, no progress) is alive
    # but stuck (a dead node process is restarted instead): it is left out of flow control
    # and what it misses is reported (exit 3); 0 = wait for it forever. ASSUMPTION: 30 s,
    # >10x the longest callback measured (the reacquisition fit and its products, ~2 s).
    ack_stall_timeout: 30.0
    wait_for_subscribers: 0     # wait until every topic has this many subscribers
    subscriber_wait_timeout: 10.0
    read_ahead_batches: 64      # read-ahead queue, batches
    read_ahead_batch: 256       # messages per read-ahead batch
    # A reader thread beside playback ("on"), or reading in the playing thread ("off").
    # "auto": off under max, where the publisher never waits and a reader thread trading the
    # GIL with it per sqlite3 row cost it more than the reading (bench/bench_player.py,
    # docs/performance.md); on at a rate, where storage latency must not delay a message.
    read_ahead_thread: auto
    progress: true              # progress line on stderr
    progress_period: 1.0        # s between progress lines
    state_period: 1.0           # s between ~/state republications (also on every change)
    control_timeout: 5.0        # s a play_next/burst/seek call waits for playback
    drain_timeout: 5.0          # s to wait at the end for reliable delivery
    check_header_stamps: true   # report header stamps running backwards (per topic)
