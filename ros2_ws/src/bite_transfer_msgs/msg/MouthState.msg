# Tracked mouth of the person (ARCHITECTURE.md "Frames and units": mouth frame).
std_msgs/Header header      # header.frame_id: the frame the pose is expressed in (usually base)
bool detected               # false when no face/mouth is visible; then the other fields are stale
geometry_msgs/Pose pose     # mouth frame: origin at mouth centre on the face plane, +z out of the mouth [m]
float64 width               # open-mouth ellipse full axis along mouth x [m]
float64 height              # open-mouth ellipse full axis along mouth y [m]
bool is_open
float32 confidence          # [0, 1]
