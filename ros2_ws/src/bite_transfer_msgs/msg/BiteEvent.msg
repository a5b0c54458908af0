# One bite the (simulated) person took (fake_hardware: /sim/bite, ARCHITECTURE.md "Node graph").
std_msgs/Header header      # stamp: when the person bit; frame_id: base
uint32 index                # 1 for the first bite of the current food item
string food_type            # "carrot", "cantaloupe", "celery", "strawberry" or "custom"
float64 volume_taken        # [m^3] the part of the food that was inside the mouth
float64 volume_left         # [m^3] what stays on the fork (0: all eaten)
float64 volume_initial      # [m^3] the whole food item before its first bite
