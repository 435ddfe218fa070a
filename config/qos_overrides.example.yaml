# Per-topic QoS overrides for the player (rosbag2's --qos-profile-overrides-path format).
# Keys are topic names as recorded in the bag (the remapped name is accepted too).
# Omitted keys keep what the player adapted from the recorded publishers.
/iru/rates:
  reliability: reliable       # reliable | best_effort
  history: keep_last          # keep_last | keep_all
  depth: 200
  durability: volatile        # volatile | transient_local
/aacs/mode:
  durability: transient_local # late joiners get the last mode
  depth: 1
  deadline: {sec: 2, nsec: 0}
