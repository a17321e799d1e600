<mujoco model="digiteyes_full">
  <compiler angle="radian" autolimits="true" boundmass="1e-4" boundinertia="1e-9"/>
  <option gravity="0 -9.81 0"/>
  <visual>
    <quality shadowsize="0" offsamples="0" numslices="12" numstacks="6" numquads="1"/>
    <headlight ambient="0.6 0.6 0.6" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
    <global offwidth="640" offheight="480"/>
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
    <camera name="mono_cam" pos="0.1191287769 0.4693029074 -0.0463076336" xyaxes="-0.1736481777 -0 -0.984807753 -0.9698463104 0.1736481777 0.1710100717" fovy="45"/>
    <body name="palm_body" childclass="hand">
      <freejoint name="palm_free"/>
      <geom name="palm" class="skin" type="box" size="0.045 0.012 0.046" pos="0 0 0"/>
      <site name="palm" class="marker"/>
      <body name="index_abd" pos="0.045 0 -0.033" quat="0.7071067812 -0.7071067812 0 0">
        <joint name="index_abd" class="hand_joint" range="-0.35 0.35"/>
        <site name="index_abd" class="marker"/>
        <body name="index_mcp" pos="0 0 0" quat="0.7071067812 -0.7071067812 0 0">
          <joint name="index_mcp" class="hand_joint" range="-0.35 1.57"/>
          <site name="index_mcp" class="marker"/>
          <geom name="index_proximal" class="skin" type="capsule" fromto="0 0 0 0.042 0 0" size="0.0085"/>
          <body name="index_pip" pos="0.042 0 0" quat="1 0 0 0">
            <joint name="index_pip" class="hand_joint" range="0 1.75"/>
            <site name="index_pip" class="marker"/>
            <geom name="index_middle" class="skin" type="capsule" fromto="0 0 0 0.025 0 0" size="0.0078"/>
            <body name="index_dip" pos="0.025 0 0" quat="1 0 0 0">
              <joint name="index_dip" class="hand_joint" range="0 1.4"/>
              <site name="index_dip" class="marker"/>
              <geom name="index_distal" class="skin" type="capsule" fromto="0 0 0 0.019 0 0" size="0.0072"/>
              <site name="index_tip" class="marker" pos="0.019 0 0"/>
            </body>
          </body>
        </body>
      </body>
      <body name="middle_abd" pos="0.048 0 -0.011" quat="0.7071067812 -0.7071067812 0 0">
        <joint name="middle_abd" class="hand_joint" range="-0.3 0.3"/>
        <site name="middle_abd" class="marker"/>
        <body name="middle_mcp" pos="0 0 0" quat="0.7071067812 -0.7071067812 0 0">
          <joint name="middle_mcp" class="hand_joint" range="-0.35 1.57"/>
          <site name="middle_mcp" class="marker"/>
          <geom name="middle_proximal" class="skin" type="capsule" fromto="0 0 0 0.046 0 0" size="0.0088"/>
          <body name="middle_pip" pos="0.046 0 0" quat="1 0 0 0">
            <joint name="middle_pip" class="hand_joint" range="0 1.75"/>
            <site name="middle_pip" class="marker"/>
            <geom name="middle_middle" class="skin" type="capsule" fromto="0 0 0 0.028 0 0" size="0.008"/>
            <body name="middle_dip" pos="0.028 0 0" quat="1 0 0 0">
              <joint name="middle_dip" class="hand_joint" range="0 1.4"/>
              <site name="middle_dip" class="marker"/>
              <geom name="middle_distal" class="skin" type="capsule" fromto="0 0 0 0.02 0 0" size="0.0074"/>
              <site name="middle_tip" class="marker" pos="0.02 0 0"/>
            </body>
          </body>
        </body>
      </body>
      <body name="ring_abd" pos="0.045 0 0.011" quat="0.7071067812 -0.7071067812 0 0">
        <joint name="ring_abd" class="hand_joint" range="-0.3 0.3"/>
        <site name="ring_abd" class="marker"/>
        <body name="ring_mcp" pos="0 0 0" quat="0.7071067812 -0.7071067812 0 0">
          <joint name="ring_mcp" class="hand_joint" range="-0.35 1.57"/>
          <site name="ring_mcp" class="marker"/>
          <geom name="ring_proximal" class="skin" type="capsule" fromto="0 0 0 0.043 0 0" size="0.0083"/>
          <body name="ring_pip" pos="0.043 0 0" quat="1 0 0 0">
            <joint name="ring_pip" class="hand_joint" range="0 1.75"/>
            <site name="ring_pip" class="marker"/>
            <geom name="ring_middle" class="skin" type="capsule" fromto="0 0 0 0.026 0 0" size="0.0076"/>
            <body name="ring_dip" pos="0.026 0 0" quat="1 0 0 0">
              <joint name="ring_dip" class="hand_joint" range="0 1.4"/>
              <site name="ring_dip" class="marker"/>
              <geom name="ring_distal" class="skin" type="capsule" fromto="0 0 0 0.019 0 0" size="0.007"/>
              <site name="ring_tip" class="marker" pos="0.019 0 0"/>
            </body>
          </body>
        </body>
      </body>
      <body name="little_abd" pos="0.04 0 0.032" quat="0.7071067812 -0.7071067812 0 0">
        <joint name="little_abd" class="hand_joint" range="-0.45 0.45"/>
        <site name="little_abd" class="marker"/>
        <body name="little_mcp" pos="0 0 0" quat="0.7071067812 -0.7071067812 0 0">
          <joint name="little_mcp" class="hand_joint" range="-0.35 1.57"/>
          <site name="little_mcp" class="marker"/>
          <geom name="little_proximal" class="skin" type="capsule" fromto="0 0 0 0.034 0 0" size="0.0074"/>
          <body name="little_pip" pos="0.034 0 0" quat="1 0 0 0">
            <joint name="little_pip" class="hand_joint" range="0 1.75"/>
            <site name="little_pip" class="marker"/>
            <geom name="little_middle" class="skin" type="capsule" fromto="0 0 0 0.02 0 0" size="0.0068"/>
            <body name="little_dip" pos="0.02 0 0" quat="1 0 0 0">
              <joint name="little_dip" class="hand_joint" range="0 1.4"/>
              <site name="little_dip" class="marker"/>
              <geom name="little_distal" class="skin" type="capsule" fromto="0 0 0 0.017 0 0" size="0.0062"/>
              <site name="little_tip" class="marker" pos="0.017 0 0"/>
            </body>
          </body>
        </body>
      </body>
      <body name="thumb_cmc_abd" pos="-0.03 -0.004 -0.04" quat="0.6367122522 -0.6367122522 0.3075670788 0.3075670788">
        <joint name="thumb_cmc_abd" class="hand_joint" range="-0.5 1"/>
        <site name="thumb_cmc_abd" class="marker"/>
        <body name="thumb_cmc_flex" pos="0 0 0" quat="0.7071067812 -0.7071067812 0 0">
          <joint name="thumb_cmc_flex" class="hand_joint" range="-0.6 0.8"/>
          <site name="thumb_cmc_flex" class="marker"/>
          <geom name="thumb_metacarpal" class="skin" type="capsule" fromto="0 0 0 0.04 0 0" size="0.0115"/>
          <body name="thumb_mcp_abd" pos="0.04 0 0" quat="0.7071067812 0.7071067812 0 0">
            <joint name="thumb_mcp_abd" class="hand_joint" range="-0.3 0.3"/>
            <site name="thumb_mcp_abd" class="marker"/>
            <body name="thumb_mcp_flex" pos="0 0 0" quat="0.7071067812 -0.7071067812 0 0">
              <joint name="thumb_mcp_flex" class="hand_joint" range="-0.2 1"/>
              <site name="thumb_mcp_flex" class="marker"/>
              <geom name="thumb_proximal" class="skin" type="capsule" fromto="0 0 0 0.032 0 0" size="0.01"/>
              <body name="thumb_ip" pos="0.032 0 0" quat="1 0 0 0">
                <joint name="thumb_ip" class="hand_joint" range="-0.3 1.3"/>
                <site name="thumb_ip" class="marker"/>
                <geom name="thumb_distal" class="skin" type="capsule" fromto="0 0 0 0.026 0 0" size="0.0092"/>
                <site name="thumb_tip" class="marker" pos="0.026 0 0"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <keyframe>
    <key name="start" qpos="0 0.12 0 1 0 0 0 0.28 0.25 0.25 0.15 0.09 0.25 0.25 0.15 -0.1 0.25 0.25 0.15 -0.3 0.25 0.25 0.15 0.35 0.1 0 0.15 0.15"/>
  </keyframe>
</mujoco>
