rosbag2_bagfile_information:
  compression_format: ""
  compression_mode: ""
  custom_data: ~
  duration:
    nanoseconds: 20000000
  files:
    - duration:
        nanoseconds: 20000000
      message_count: 1008
      path: 000.mcap
      starting_time:
        nanoseconds_since_epoch: 0
  message_count: 1008
  relative_file_paths:
    - 000.mcap
  ros_distro: jazzy
  starting_time:
    nanoseconds_since_epoch: 0
  storage_identifier: mcap
  topics_with_message_count:
    - message_count: 201
      topic_metadata:
        name: /plant/state
        offered_qos_profiles:
          - avoid_ros_namespace_conventions: false
            deadline:
              nsec: 854775807
              sec: 9223372036
            depth: 0
            durability: volatile
            history: unknown
            lifespan:
              nsec: 854775807
              sec: 9223372036
            liveliness: automatic
            liveliness_lease_duration:
              nsec: 854775807
              sec: 9223372036
            reliability: reliable
        serialization_format: cdr
        type: sccdc_msgs/msg/PlantState
        type_description_hash: RIHS01_c78d8a7080c3744c00cc35da8807a2f6e04c9519af2dcdbc6992ec48a2b95ac0
    - message_count: 201
      topic_metadata:
        name: /eso/estimate
        offered_qos_profiles:
          - avoid_ros_namespace_conventions: false
            deadline:
              nsec: 854775807
              sec: 9223372036
            depth: 0
            durability: volatile
            history: unknown
            lifespan:
              nsec: 854775807
              sec: 9223372036
            liveliness: automatic
            liveliness_lease_duration:
              nsec: 854775807
              sec: 9223372036
            reliability: reliable
        serialization_format: cdr
        type: sccdc_msgs/msg/EsoEstimate
        type_description_hash: RIHS01_c9e31a199dd94024e7cc59d8566beefbf7d360e745b0b65dc26f37d9ff19a904
    - message_count: 201
      topic_metadata:
        name: /controller/command
        offered_qos_profiles:
          - avoid_ros_namespace_conventions: false
            deadline:
              nsec: 854775807
              sec: 9223372036
            depth: 0
            durability: volatile
            history: unknown
            lifespan:
              nsec: 854775807
              sec: 9223372036
            liveliness: automatic
            liveliness_lease_duration:
              nsec: 854775807
              sec: 9223372036
            reliability: reliable
        serialization_format: cdr
        type: sccdc_msgs/msg/ControlCommand
        type_description_hash: RIHS01_1644bde70034beb26935eef4236f0489c11fda606ca671252d6fb5bafaa8d9c9
    - message_count: 201
      topic_metadata:
        name: /controller/status
        offered_qos_profiles:
          - avoid_ros_namespace_conventions: false
            deadline:
              nsec: 854775807
              sec: 9223372036
            depth: 0
            durability: volatile
            history: unknown
            lifespan:
              nsec: 854775807
              sec: 9223372036
            liveliness: automatic
            liveliness_lease_duration:
              nsec: 854775807
              sec: 9223372036
            reliability: reliable
        serialization_format: cdr
        type: sccdc_msgs/msg/ConstraintStatus
        type_description_hash: RIHS01_4bd9dfd62b8405a511b07471fdcd1d1728686911bcf48e6cc44728a3fb64f07f
    - message_count: 3
      topic_metadata:
        name: /diagnostics
        offered_qos_profiles:
          - avoid_ros_namespace_conventions: false
            deadline:
              nsec: 854775807
              sec: 9223372036
            depth: 0
            durability: volatile
            history: unknown
            lifespan:
              nsec: 854775807
              sec: 9223372036
            liveliness: automatic
            liveliness_lease_duration:
              nsec: 854775807
              sec: 9223372036
            reliability: reliable
          - avoid_ros_namespace_conventions: false
            deadline:
              nsec: 854775807
              sec: 9223372036
            depth: 0
            durability: volatile
            history: unknown
            lifespan:
              nsec: 854775807
              sec: 9223372036
            liveliness: automatic
            liveliness_lease_duration:
              nsec: 854775807
              sec: 9223372036
            reliability: reliable
          - avoid_ros_namespace_conventions: false
            deadline:
              nsec: 854775807
              sec: 9223372036
            depth: 0
            durability: volatile
            history: unknown
            lifespan:
              nsec: 854775807
              sec: 9223372036
            liveliness: automatic
            liveliness_lease_duration:
              nsec: 854775807
              sec: 9223372036
            reliability: reliable
        serialization_format: cdr
        type: diagnostic_msgs/msg/DiagnosticArray
        type_description_hash: RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e
    - message_count: 201
      topic_metadata:
        name: /clock
        offered_qos_profiles:
          - avoid_ros_namespace_conventions: false
            deadline:
              nsec: 854775807
              sec: 9223372036
            depth: 0
            durability: volatile
            history: unknown
            lifespan:
              nsec: 854775807
              sec: 9223372036
            liveliness: automatic
            liveliness_lease_duration:
              nsec: 854775807
              sec: 9223372036
            reliability: reliable
        serialization_format: cdr
        type: rosgraph_msgs/msg/Clock
        type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
    - message_count: 0
      topic_metadata:
        name: /supervisor/stop
        offered_qos_profiles: []
        serialization_format: cdr
        type: std_msgs/msg/String
        type_description_hash: RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18
  version: 9
