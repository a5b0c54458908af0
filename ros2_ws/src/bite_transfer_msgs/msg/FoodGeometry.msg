# Geometry of the food item on the fork (ARCHITECTURE.md "Interfaces").
# header.frame_id names the frame the perception result was computed in (usually fork_tip).
std_msgs/Header header
string food_type            # "carrot", "cantaloupe", "celery", "strawberry" or "custom"
shape_msgs/Mesh mesh        # watertight triangle mesh in the food frame [m]
geometry_msgs/Pose pose_on_fork  # p_f: pose of the food frame in the fork_tip frame [m, quaternion x y z w]
geometry_msgs/Vector3 extents    # bounding-box extents along food x, y, z [m]
float64 volume              # [m^3]
float64 mass                # [kg]; 0 when unknown
