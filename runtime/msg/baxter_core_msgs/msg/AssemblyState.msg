# baxter_core_msgs/AssemblyState: the wire definition drape speaks (fields and constants only;
# Baxter's documented original is in RethinkRobotics/baxter_common). Its ROS 1 MD5 sum must equal
# the robot's: runtime/tests/ros_messages.rs checks it.

bool ready
bool enabled
bool stopped
bool error
uint8 estop_button
uint8 ESTOP_BUTTON_UNPRESSED = 0
uint8 ESTOP_BUTTON_PRESSED = 1
uint8 ESTOP_BUTTON_UNKNOWN = 2
uint8 ESTOP_BUTTON_RELEASED = 3
uint8 estop_source
uint8 ESTOP_SOURCE_NONE = 0
uint8 ESTOP_SOURCE_USER = 1
uint8 ESTOP_SOURCE_UNKNOWN = 2
uint8 ESTOP_SOURCE_FAULT = 3
uint8 ESTOP_SOURCE_BRAIN = 4
