# Every advisory issued from one surveillance snapshot.
std_msgs/Header header          # stamp = time of the aircraft states evaluated
ConflictAdvisory[] advisories
