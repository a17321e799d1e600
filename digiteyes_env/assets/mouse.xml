<mujoco model="digiteyes_mouse">
  <compiler angle="radian" autolimits="true" boundmass="1e-4" boundinertia="1e-9"/>
  <option gravity="0 -9.81 0"/>
  <visual>
    <quality shadowsize="0" offsamples="0" numslices="12" numstacks="6" numquads="1"/>
    <headlight ambient="0.6 0.6 0.6" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <global offwidth="320" offheight="240"/>
  </visual>
  <asset>
    <material name="skin" rgba="0.85 0.85 0.85 1" specular="0" shininess="0"/>
    <material name="table" rgba="0.22 0.22 0.22 1" specular="0" shininess="0"/>
  </asset>
  <default>
    <default class="hand">
      <default class="skin"><geom material="skin" contype="0" conaffinity="0"/></default>
      <default class="hand_joint"><joint type="hinge" axis="0 0 1" limited="true" damping="0.01"/></default>
      <default class="marker"><site size="0.002" group="5" rgba="1 0 0 1"/></default>
    </default>
  </default>
  <worldbody>
    <light name="overhead" directional="true" pos="0 1 0" dir="0 -1 0" diffuse="0.15 0.15 0.15" specular="0 0 0" castshadow="false"/>
    <geom name="table" type="plane" size="1 1 0.5" quat="0.7071067812 -0.7071067812 0 0" material="table"/>
    <camera name="mouse_cam" pos="0.1064333236 0.3057883832 -0.2050492824" xyaxes="-0.9396926208 1.400252646e-17 -0.3420201433 -0.2961981327 0.5 0.8137976813" fovy="42"/>
    <body name="palm_body" childclass="hand">
      <joint name="palm_x" type="slide" axis="1 0 0" range="-0.05 0.05"/>
      <joint name="palm_z" type="slide" axis="0 0 1" range="-0.04 0.04"/>
      <joint name="palm_ry" type="hinge" axis="0 1 0" range="-0.4 0.4"/>
      <geom name="palm" class="skin" type="box" size="0.045 0.012 0.04" pos="0 0.012 0"/>
      <site name="palm" class="marker"/>
      <body name="index_abd" pos="0.045 0.0095 -0.022" quat="0.7071067812 -0.7071067812 0 0">
        <site name="index_abd" class="marker"/>
        <body name="index_mcp" pos="0 0 0" quat="0.7071067812 -0.7071067812 0 0">
          <joint name="index_mcp" class="hand_joint" range="-1 0"/>
          <site name="index_mcp" class="marker"/>
          <geom name="index_proximal" class="skin" type="capsule" fromto="0 0 0 0.042 0 0" size="0.0095"/>
          <body name="index_pip" pos="0.042 0 0" quat="1 0 0 0">
            <joint name="index_pip" class="hand_joint" range="-0.1 1.2"/>
            <site name="index_pip" class="marker"/>
            <geom name="index_middle" class="skin" type="capsule" fromto="0 0 0 0.025 0 0" size="0.0088"/>
            <body name="index_dip" pos="0.025 0 0" quat="1 0 0 0">
              <joint name="index_dip" class="hand_joint" range="0 0.9"/>
              <site name="index_dip" class="marker"/>
              <geom name="index_distal" class="skin" type="capsule" fromto="0 0 0 0.019 0 0" size="0.008"/>
              <site name="index_tip" class="marker" pos="0.019 0 0"/>
            </body>
          </body>
        </body>
      </body>
      <body name="little_abd" pos="0.04 0.0082 0.03" quat="0.7071067812 -0.7071067812 0 0">
        <joint name="little_abd" class="hand_joint" range="-0.6 0.25"/>
        <site name="little_abd" class="marker"/>
        <body name="little_mcp" pos="0 0 0" quat="0.7071067812 -0.7071067812 0 0">
          <site name="little_mcp" class="marker"/>
          <geom name="little_proximal" class="skin" type="capsule" fromto="0 0 0 0.034 0 0" size="0.0082"/>
          <body name="little_pip" pos="0.034 0 0" quat="1 0 0 0">
            <site name="little_pip" class="marker"/>
            <geom name="little_middle" class="skin" type="capsule" fromto="0 0 0 0.02 0 0" size="0.0076"/>
            <body name="little_dip" pos="0.02 0 0" quat="1 0 0 0">
              <site name="little_dip" class="marker"/>
              <geom name="little_distal" class="skin" type="capsule" fromto="0 0 0 0.017 0 0" size="0.007"/>
              <site name="little_tip" class="marker" pos="0.017 0 0"/>
            </body>
          </body>
        </body>
      </body>
      <body name="thumb_abd" pos="-0.005 0.01 -0.042" quat="0.6512884747 -0.6512884747 0.2753603506 0.2753603506">
        <joint name="thumb_abd" class="hand_joint" range="-0.4 0.9"/>
        <site name="thumb_abd" class="marker"/>
        <body name="thumb_mcp" pos="0 0 0" quat="0.7071067812 -0.7071067812 0 0">
          <site name="thumb_mcp" class="marker"/>
          <geom name="thumb_proximal" class="skin" type="capsule" fromto="0 0 0 0.034 0 0" size="0.01"/>
          <body name="thumb_ip" pos="0.034 0 0" quat="1 0 0 0">
            <site name="thumb_ip" class="marker"/>
            <geom name="thumb_distal" class="skin" type="capsule" fromto="0 0 0 0.028 0 0" size="0.0092"/>
            <site name="thumb_tip" class="marker" pos="0.028 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <keyframe>
    <key name="start" qpos="0 0 0 -0.35 0.3 0.15 -0.1 0"/>
  </keyframe>
</mujoco>
