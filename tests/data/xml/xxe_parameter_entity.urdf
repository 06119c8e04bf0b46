<?xml version="1.0"?>
<!-- XXE through a parameter entity (an external DTD fetched while the DOCTYPE is read). -->
<!DOCTYPE robot [
  <!ENTITY % remote SYSTEM "file:///etc/passwd">
  %remote;
]>
<robot name="x">
  <link name="body"/>
</robot>
