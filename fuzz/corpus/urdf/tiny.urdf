<robot name="r"><link name="base_link"/><link name="pusher_link"/>
<joint name="j" type="revolute"><parent link="base_link"/><child link="pusher_link"/>
<origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>