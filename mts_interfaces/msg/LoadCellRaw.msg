# Raw load-cell ADC readings (HX711-class, 24-bit two's complement) at the device boundary.
std_msgs/Header header         # stamp: instant of conversion
string[] name                  # cell names, e.g. left, right
int32[] adc_counts             # ADC counts (signed, -2^23 .. 2^23-1)
