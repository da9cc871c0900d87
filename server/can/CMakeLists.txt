# can/: drive links over CAN. Transport (SocketCAN, local unix bus), the I/O-free CANopen master
# core (CiA 301/402), emulated nodes, and the CAN rig behind core::Rig.
add_library(matbench_can STATIC
  fd_io.cc
  socketcan.cc
  unix_bus.cc
  canopen.cc
  cia402.cc
  rig_config.cc
  eds.cc
  master.cc
  emulator.cc
  can_rig.cc
  can_service.cc
  link_watch.cc
)
target_link_libraries(matbench_can
  PUBLIC matbench::core matbench::plant matbench::include nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE matbench::warnings)
add_library(matbench::can ALIAS matbench_can)
