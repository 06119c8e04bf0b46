<?xml version="1.0"?>
<!-- XXE: an external entity that would read a local file into the robot's name. -->
<!DOCTYPE robot [
  <!ENTITY secret SYSTEM "file:///etc/passwd">
]>
<robot name="&secret;">
  <link name="body"/>
</robot>
