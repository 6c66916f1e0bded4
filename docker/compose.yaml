# The railmpc graph across containers, one service per node, on one network, as it would run across
# machines. Discovery is opened to the compose subnet (the multi-host opt-in; the default everywhere
# else in the project is LOCALHOST). Start:  docker compose -f docker/compose.yaml up --build
x-node: &node
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: railmpc:jazzy
  networks: [railmpc]
  environment:
    ROS_DOMAIN_ID: "42"
    ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
  volumes:
    - ./runs:/railmpc/runs

services:
  track:
    <<: *node
    command: ["ros2", "run", "track_node", "track", "--ros-args", "--params-file", "/railmpc/ros2_ws/params/railmpc.yaml"]
  sim:
    <<: *node
    command: ["ros2", "run", "sim_node", "sim", "--ros-args", "--params-file", "/railmpc/ros2_ws/params/railmpc.yaml"]
  controller:
    <<: *node
    command: ["ros2", "run", "controller_node", "controller", "--ros-args", "--params-file", "/railmpc/ros2_ws/params/railmpc.yaml"]
  recorder:
    <<: *node
    command: ["ros2", "run", "recorder", "record", "--ros-args", "--params-file", "/railmpc/ros2_ws/params/railmpc.yaml"]

networks:
  railmpc: {}
