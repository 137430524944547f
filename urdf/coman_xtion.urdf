<?xml version="1.0"?>
<!-- COMAN lower body (15 DoF + floating Waist), made by comanwalk.robot.urdfgen from
     comanwalk/data/coman_lower_body.json (IIT iit-coman-ros-pkg a16270b, BSD-3-Clause;
     drive data from HDallali/CoManRobotranSimulator). Arms locked, with Xtion staff.
     Do not edit by hand: run `python -m comanwalk.robot.urdfgen`. -->
<robot name="coman_xtion">
  <link name="Waist">
    <inertial><origin xyz="-0.02664300663 -0.0006164998324 0.05258464257" rpy="0 0 0"/><mass value="1.8108695"/><inertia ixx="0.005105423733" ixy="-5.999120463e-05" ixz="0.001688138943" iyy="0.006264063858" iyz="1.669216997e-05" izz="0.002473847485"/></inertial>
    <visual><origin xyz="-0.01 0 0.05" rpy="0 0 0"/><geometry><box size="0.1 0.2 0.1"/></geometry><material name="torso"><color rgba="0.75 0.75 0.78 1"/></material></visual>
  </link>
  <link name="DWL">
    <inertial><origin xyz="0.00042999707 -0.0097650317 0.033011157" rpy="0 0 0"/><mass value="0.54588774"/><inertia ixx="0.00097126578" ixy="-7.2101244e-07" ixz="1.1440119e-06" iyy="0.00074686706" iyz="-0.00017450917" izz="0.00062196235"/></inertial>
  </link>
  <link name="DWS">
    <inertial><origin xyz="-0.0021273416 0.0033575235 -0.0010076896" rpy="0 0 0"/><mass value="0.75398402"/><inertia ixx="0.00034093348" ixy="-6.2120042e-06" ixz="-1.3863473e-06" iyy="0.00039581916" iyz="1.443019e-06" izz="0.00037449753"/></inertial>
  </link>
  <link name="DWYTorso">
    <inertial><origin xyz="-0.0189067 7.22726e-06 0.057508" rpy="0 0 0"/><mass value="16.0961"/><inertia ixx="0.644138" ixy="-7.526e-06" ixz="-0.00937118" iyy="0.427835" iyz="1.229e-06" izz="0.257333"/></inertial>
    <visual><origin xyz="-0.02 0 0.09" rpy="0 0 0"/><geometry><box size="0.12 0.22 0.22"/></geometry><material name="torso"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <visual><origin xyz="-0.012 -0.13 0" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.42"/></geometry><material name="torso"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <visual><origin xyz="-0.012 0.13 0" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.42"/></geometry><material name="torso"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <visual><origin xyz="0.05 0 0.36" rpy="0 0 0"/><geometry><cylinder radius="0.01" length="0.24"/></geometry><material name="joint"><color rgba="0.85 0.55 0.15 1"/></material></visual>
    <visual><origin xyz="0.055 0 0.48" rpy="0 0 0"/><geometry><box size="0.04 0.18 0.04"/></geometry><material name="foot"><color rgba="0.20 0.20 0.22 1"/></material></visual>
  </link>
  <link name="RHipMot">
    <inertial><origin xyz="-0.0003269678 -0.023587321 -0.00026496509" rpy="0 0 0"/><mass value="0.89258227"/><inertia ixx="0.00047672294" ixy="-3.9936567e-06" ixz="-2.4802574e-06" iyy="0.0005458038" iyz="-3.3389575e-06" izz="0.0005126859"/></inertial>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.035" length="0.06"/></geometry><material name="joint"><color rgba="0.85 0.55 0.15 1"/></material></visual>
  </link>
  <link name="RThighUpLeg">
    <inertial><origin xyz="0.0012591632 -0.016896372 -0.058903336" rpy="0 0 0"/><mass value="1.0246101"/><inertia ixx="0.0009165719" ixy="-1.4449904e-06" ixz="-1.6685011e-05" iyy="0.00104849584" iyz="2.5492874e-05" izz="0.00068637197"/></inertial>
    <visual><origin xyz="0 0 -0.05" rpy="0 0 0"/><geometry><cylinder radius="0.035" length="0.1"/></geometry><material name="leg"><color rgba="0.30 0.45 0.70 1"/></material></visual>
  </link>
  <link name="RThighLowLeg">
    <inertial><origin xyz="0.00098720058 0.00067037262 -0.075716843" rpy="0 0 0"/><mass value="1.7001134"/><inertia ixx="0.0038979546" ixy="1.7802399e-06" ixz="2.6403262e-05" iyy="0.0039360845" iyz="4.522711e-05" izz="0.00090218711"/></inertial>
    <visual><origin xyz="0 0 -0.06" rpy="0 0 0"/><geometry><cylinder radius="0.035" length="0.12"/></geometry><material name="leg"><color rgba="0.30 0.45 0.70 1"/></material></visual>
  </link>
  <link name="RLowLeg">
    <inertial><origin xyz="0.0024612666 -0.0053099614 -0.08598948" rpy="0 0 0"/><mass value="1.4098179"/><inertia ixx="0.0040604004" ixy="1.1227206e-05" ixz="1.2260973e-05" iyy="0.004005652855" iyz="0.00051899176" izz="0.0012414054"/></inertial>
    <visual><origin xyz="0 0 -0.1" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.2"/></geometry><material name="leg"><color rgba="0.30 0.45 0.70 1"/></material></visual>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.038" length="0.08"/></geometry><material name="joint"><color rgba="0.85 0.55 0.15 1"/></material></visual>
  </link>
  <link name="RFootmot">
    <inertial><origin xyz="0.00088067281 -0.00092224881 0.00023038476" rpy="0 0 0"/><mass value="0.72992131"/><inertia ixx="0.00032034425" ixy="7.6346303e-06" ixz="2.5430158e-07" iyy="0.00036584358" iyz="-3.6889276e-06" izz="0.00036065156"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.03" length="0.07"/></geometry><material name="joint"><color rgba="0.85 0.55 0.15 1"/></material></visual>
  </link>
  <link name="RFoot">
    <inertial><origin xyz="0.00969210464 -0.0090460227 -0.043062308" rpy="0 0 0"/><mass value="0.66646684"/><inertia ixx="0.0012944808" ixy="-9.2387693e-05" ixz="0.00020080105" iyy="0.0015851846" iyz="0.00027599327" izz="0.0013326766"/></inertial>
    <visual><origin xyz="0.03 0 -0.07" rpy="0 0 0"/><geometry><box size="0.2 0.1 0.04"/></geometry><material name="foot"><color rgba="0.20 0.20 0.22 1"/></material></visual>
    <collision><origin xyz="0.03 0 -0.07" rpy="0 0 0"/><geometry><box size="0.2 0.1 0.04"/></geometry></collision>
  </link>
  <link name="LHipMot">
    <inertial><origin xyz="-0.0003269678 0.023587321 -0.00026496509" rpy="0 0 0"/><mass value="0.89258227"/><inertia ixx="0.00047672294" ixy="3.9936567e-06" ixz="-2.4802574e-06" iyy="0.0005458038" iyz="3.3389575e-06" izz="0.0005126859"/></inertial>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.035" length="0.06"/></geometry><material name="joint"><color rgba="0.85 0.55 0.15 1"/></material></visual>
  </link>
  <link name="LThighUpLeg">
    <inertial><origin xyz="0.0012591632 0.016896372 -0.058903336" rpy="0 0 0"/><mass value="1.0246101"/><inertia ixx="0.0009165719" ixy="1.4449904e-06" ixz="-1.6685011e-05" iyy="0.00104849584" iyz="-2.5492874e-05" izz="0.00068637197"/></inertial>
    <visual><origin xyz="0 0 -0.05" rpy="0 0 0"/><geometry><cylinder radius="0.035" length="0.1"/></geometry><material name="leg"><color rgba="0.30 0.45 0.70 1"/></material></visual>
  </link>
  <link name="LThighLowLeg">
    <inertial><origin xyz="0.00098720058 -0.00067037262 -0.075716843" rpy="0 0 0"/><mass value="1.7001134"/><inertia ixx="0.0038979546" ixy="-1.7802399e-06" ixz="2.6403262e-05" iyy="0.0039360845" iyz="-4.522711e-05" izz="0.00090218711"/></inertial>
    <visual><origin xyz="0 0 -0.06" rpy="0 0 0"/><geometry><cylinder radius="0.035" length="0.12"/></geometry><material name="leg"><color rgba="0.30 0.45 0.70 1"/></material></visual>
  </link>
  <link name="LLowLeg">
    <inertial><origin xyz="0.0024612666 0.0053099614 -0.085989484" rpy="0 0 0"/><mass value="1.4098179"/><inertia ixx="0.0040604004" ixy="-1.1227206e-05" ixz="1.2260973e-05" iyy="0.004005652855" iyz="-0.00051899176" izz="0.0012414054"/></inertial>
    <visual><origin xyz="0 0 -0.1" rpy="0 0 0"/><geometry><cylinder radius="0.03" length="0.2"/></geometry><material name="leg"><color rgba="0.30 0.45 0.70 1"/></material></visual>
    <visual><origin xyz="0 0 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.038" length="0.08"/></geometry><material name="joint"><color rgba="0.85 0.55 0.15 1"/></material></visual>
  </link>
  <link name="LFootmot">
    <inertial><origin xyz="0.00088067281 0.00092224881 0.00023038476" rpy="0 0 0"/><mass value="0.72992131"/><inertia ixx="0.00032034425" ixy="-7.6346303e-06" ixz="2.5430158e-07" iyy="0.00036584358" iyz="3.6889276e-06" izz="0.00036065156"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.03" length="0.07"/></geometry><material name="joint"><color rgba="0.85 0.55 0.15 1"/></material></visual>
  </link>
  <link name="LFoot">
    <inertial><origin xyz="0.0096921046 0.0090460227 -0.043062308" rpy="0 0 0"/><mass value="0.66646684"/><inertia ixx="0.0012944808" ixy="9.2387693e-05" ixz="0.00020080105" iyy="0.0015851846" iyz="-0.00027599327" izz="0.0013326766"/></inertial>
    <visual><origin xyz="0.03 0 -0.07" rpy="0 0 0"/><geometry><box size="0.2 0.1 0.04"/></geometry><material name="foot"><color rgba="0.20 0.20 0.22 1"/></material></visual>
    <collision><origin xyz="0.03 0 -0.07" rpy="0 0 0"/><geometry><box size="0.2 0.1 0.04"/></geometry></collision>
  </link>
  <joint name="WaistLat" type="revolute">
    <parent link="Waist"/><child link="DWL"/>
    <origin xyz="0.020281504 0 0.11912053" rpy="0 0 0"/><axis xyz="0.9396926208 0 0.3420201433"/>
    <limit lower="-0.5236" upper="0.5235" effort="50" velocity="4"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="WaistSag" type="revolute">
    <parent link="DWL"/><child link="DWS"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.3491" upper="0.8727" effort="50" velocity="4"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="WaistYaw" type="revolute">
    <parent link="DWS"/><child link="DWYTorso"/>
    <origin xyz="0 0 0.04749999" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.3963" upper="1.3962" effort="50" velocity="4"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="RHipSag" type="revolute">
    <parent link="Waist"/><child link="RHipMot"/>
    <origin xyz="0 -0.023 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.9199" upper="0.7854" effort="50" velocity="4"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="RHipLat" type="revolute">
    <parent link="RHipMot"/><child link="RThighUpLeg"/>
    <origin xyz="0 -0.0496 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-1.0472" upper="0.4363" effort="50" velocity="4"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="RHipYaw" type="revolute">
    <parent link="RThighUpLeg"/><child link="RThighLowLeg"/>
    <origin xyz="0 0 -0.1024" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.8727" upper="0.8727" effort="50" velocity="4"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="RKneeSag" type="revolute">
    <parent link="RThighLowLeg"/><child link="RLowLeg"/>
    <origin xyz="0 0 -0.1234" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.1745" upper="1.9199" effort="50" velocity="4"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="RAnkLat" type="revolute">
    <parent link="RLowLeg"/><child link="RFootmot"/>
    <origin xyz="0 0 -0.201" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.6109" upper="0.6109" effort="50" velocity="4"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="RAnkSag" type="revolute">
    <parent link="RFootmot"/><child link="RFoot"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.2217" upper="1.2217" effort="50" velocity="4"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="LHipSag" type="revolute">
    <parent link="Waist"/><child link="LHipMot"/>
    <origin xyz="0 0.023 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.9199" upper="0.7854" effort="50" velocity="4"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="LHipLat" type="revolute">
    <parent link="LHipMot"/><child link="LThighUpLeg"/>
    <origin xyz="0 0.0496 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.4363" upper="1.0472" effort="50" velocity="4"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="LHipYaw" type="revolute">
    <parent link="LThighUpLeg"/><child link="LThighLowLeg"/>
    <origin xyz="0 0 -0.1024" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.8727" upper="0.8727" effort="50" velocity="4"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="LKneeSag" type="revolute">
    <parent link="LThighLowLeg"/><child link="LLowLeg"/>
    <origin xyz="0 0 -0.1234" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-0.1745" upper="1.9199" effort="50" velocity="4"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="LAnkLat" type="revolute">
    <parent link="LLowLeg"/><child link="LFootmot"/>
    <origin xyz="0 0 -0.201" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.6109" upper="0.6109" effort="50" velocity="4"/><dynamics damping="0" friction="0"/>
  </joint>
  <joint name="LAnkSag" type="revolute">
    <parent link="LFootmot"/><child link="LFoot"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.2217" upper="1.2217" effort="50" velocity="4"/><dynamics damping="0" friction="0"/>
  </joint>
</robot>
