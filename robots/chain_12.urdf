<?xml version="1.0"?>
<!-- A 12-joint serial chain for the speed benchmarks: coordinate axes in turn and one oblique axis, origins turned about one axis every other joint, full inertia tensors. -->
<robot name="chain_12">
  <link name="base">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="-0.001 0.0063 0.06" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.0178" ixy="-9.4e-05" ixz="-0.00017" iyy="0.008365000000000001" iyz="0.000233" izz="0.0115"/>
    </inertial>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0.0 0.0 0.12" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28" upper="6.28" effort="150" velocity="3.15"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.0076 0.0041 0.06" rpy="0 0 0"/>
      <mass value="2.8"/>
      <inertia ixx="0.020220000000000002" ixy="-6.8e-05" ixz="-0.000384" iyy="0.01774" iyz="0.000462" izz="0.012785000000000001"/>
    </inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.0 0.0 0.12" rpy="1.570796325 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.28" upper="6.28" effort="150" velocity="3.15"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="-0.0176 0.0128 0.06" rpy="0 0 0"/>
      <mass value="2.6"/>
      <inertia ixx="0.012685" ixy="-8.9e-05" ixz="0.00032" iyy="0.019685" iyz="-0.00045" izz="0.011985"/>
    </inertial>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.0 0.0 0.12" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.28" upper="6.28" effort="150" velocity="3.15"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="-0.0176 0.0166 0.06" rpy="0 0 0"/>
      <mass value="2.4"/>
      <inertia ixx="0.01487" ixy="0.000439" ixz="-0.000381" iyy="0.015354999999999999" iyz="-7.5e-05" izz="0.025859999999999998"/>
    </inertial>
  </link>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.0 0.0 0.12" rpy="0 -1.570796325 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28" upper="6.28" effort="150" velocity="3.15"/>
  </joint>
  <link name="link5">
    <inertial>
      <origin xyz="-0.0146 -0.0075 0.06" rpy="0 0 0"/>
      <mass value="2.2"/>
      <inertia ixx="0.017249999999999998" ixy="-0.000535" ixz="-0.000392" iyy="0.014195" iyz="0.000376" izz="0.02212"/>
    </inertial>
  </link>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.0 0.0 0.12" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.28" upper="6.28" effort="150" velocity="3.15"/>
  </joint>
  <link name="link6">
    <inertial>
      <origin xyz="-0.004 -0.0032 0.06" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.019355" ixy="-0.000858" ixz="0.000414" iyy="0.016704999999999998" iyz="0.000854" izz="0.016919999999999998"/>
    </inertial>
  </link>
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0.0 0.0 0.12" rpy="1.570796325 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.28" upper="6.28" effort="150" velocity="3.15"/>
  </joint>
  <link name="link7">
    <inertial>
      <origin xyz="0.0191 0.0065 0.06" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.014605" ixy="0.000303" ixz="-0.000674" iyy="0.017329999999999998" iyz="-0.000463" izz="0.019889999999999998"/>
    </inertial>
  </link>
  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0.0 0.0 0.12" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28" upper="6.28" effort="150" velocity="3.15"/>
  </joint>
  <link name="link8">
    <inertial>
      <origin xyz="-0.0055 0.0005 0.06" rpy="0 0 0"/>
      <mass value="1.6"/>
      <inertia ixx="0.02296" ixy="0.000258" ixz="-5.6e-05" iyy="0.014225" iyz="1.5e-05" izz="0.01293"/>
    </inertial>
  </link>
  <joint name="joint8" type="revolute">
    <parent link="link7"/>
    <child link="link8"/>
    <origin xyz="0.0 0.0 0.12" rpy="0 -1.570796325 0"/>
    <axis xyz="0.6 0 0.8"/>
    <limit lower="-6.28" upper="6.28" effort="150" velocity="3.15"/>
  </joint>
  <link name="link9">
    <inertial>
      <origin xyz="-0.0111 -0.0029 0.06" rpy="0 0 0"/>
      <mass value="1.4"/>
      <inertia ixx="0.018385" ixy="5.1e-05" ixz="-0.000327" iyy="0.01917" iyz="0.000199" izz="0.010745000000000001"/>
    </inertial>
  </link>
  <joint name="joint9" type="revolute">
    <parent link="link8"/>
    <child link="link9"/>
    <origin xyz="0.0 0.0 0.12" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.28" upper="6.28" effort="150" velocity="3.15"/>
  </joint>
  <link name="link10">
    <inertial>
      <origin xyz="-0.0185 -0.0089 0.06" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.016604999999999998" ixy="-3.5e-05" ixz="-0.000253" iyy="0.016604999999999998" iyz="-0.00019" izz="0.009585"/>
    </inertial>
  </link>
  <joint name="joint10" type="revolute">
    <parent link="link9"/>
    <child link="link10"/>
    <origin xyz="0.0 0.0 0.12" rpy="1.570796325 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28" upper="6.28" effort="150" velocity="3.15"/>
  </joint>
  <link name="link11">
    <inertial>
      <origin xyz="-0.0009 0.0183 0.06" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.021345000000000003" ixy="0.00051" ixz="-0.000163" iyy="0.02263" iyz="-0.000374" izz="0.01253"/>
    </inertial>
  </link>
  <joint name="joint11" type="revolute">
    <parent link="link10"/>
    <child link="link11"/>
    <origin xyz="0.0 0.0 0.12" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.28" upper="6.28" effort="150" velocity="3.15"/>
  </joint>
  <link name="link12">
    <inertial>
      <origin xyz="0.0099 0.0165 0.06" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.008255" ixy="-0.000117" ixz="-0.000191" iyy="0.016455" iyz="-0.000364" izz="0.018385000000000002"/>
    </inertial>
  </link>
  <joint name="joint12" type="revolute">
    <parent link="link11"/>
    <child link="link12"/>
    <origin xyz="0.0 0.0 0.12" rpy="0 -1.570796325 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.28" upper="6.28" effort="150" velocity="3.15"/>
  </joint>
  <link name="tip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="link12"/>
    <child link="tip"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    
    
  </joint>
</robot>
