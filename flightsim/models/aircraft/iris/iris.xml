<?xml version="1.0"?>
<!--
  Iris-like quadcopter for chase-sitl: 1.5 kg, X frame, 0.25 m arms, thrust-to-weight ~1.9.

  Frames: <location> is JSBSim's structural frame (x aft, y right, z up, origin at the CG);
  <direction> of a BODY force is the body frame (x forward, y right, z down).

  The rotors are four external forces pushing along body -z, in ArduPilot Quad-X order:
    m1 front-right (CCW), m2 rear-left (CCW), m3 front-left (CW), m4 rear-right (CW).
  Their magnitudes (lbf), the summed rotor drag torque about body z (lbf*ft) and the linear drag
  coefficients are written by flightsim/multirotor.py, which owns the thrust curve and motor lag.
  Rotor locations and the battery mass are overwritten from MultirotorConfig at start-up; the values
  here are the defaults. No <propulsion>: JSBSim engines/propellers add nothing but cost here.
-->
<fdm_config name="iris" version="2.0" release="BETA">
  <fileheader>
    <author>chase-sitl</author>
    <description>Iris-like quadcopter driven by external rotor forces</description>
  </fileheader>

  <metrics>
    <!-- Nominal reference values; the aerodynamics below do not use them. -->
    <wingarea unit="M2">0.05</wingarea>
    <wingspan unit="M">0.50</wingspan>
    <chord unit="M">0.10</chord>
    <htailarea unit="M2">0</htailarea>
    <htailarm unit="M">0</htailarm>
    <vtailarea unit="M2">0</vtailarea>
    <vtailarm unit="M">0</vtailarm>
    <location name="AERORP" unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>
    <location name="EYEPOINT" unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>
    <location name="VRP" unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>
  </metrics>

  <mass_balance>
    <!-- Frame, motors and props: 1.0 kg. Inertia of the whole vehicle (PX4/ArduPilot Gazebo Iris). -->
    <ixx unit="KG*M2">0.029125</ixx>
    <iyy unit="KG*M2">0.029125</iyy>
    <izz unit="KG*M2">0.055225</izz>
    <ixy unit="KG*M2">0</ixy>
    <ixz unit="KG*M2">0</ixz>
    <iyz unit="KG*M2">0</iyz>
    <emptywt unit="KG">1.0</emptywt>
    <location name="CG" unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>
    <!-- Battery and payload at the CG; its weight is set from MultirotorConfig.mass_kg. -->
    <pointmass name="battery">
      <weight unit="KG">0.5</weight>
      <location unit="M"> <x>0</x> <y>0</y> <z>0</z> </location>
    </pointmass>
  </mass_balance>

  <ground_reactions>
    <!-- Four skid feet 0.1 m below the CG. Stiff, well damped springs: ~1 mm static sag.
         Rolling friction equals dynamic friction so a BOGEY does not roll like a wheel. -->
    <contact type="BOGEY" name="foot_front_right">
      <location unit="M"> <x>-0.10</x> <y>0.10</y> <z>-0.10</z> </location>
      <static_friction>0.8</static_friction>
      <dynamic_friction>0.5</dynamic_friction>
      <rolling_friction>0.5</rolling_friction>
      <spring_coeff unit="N/M">3000</spring_coeff>
      <damping_coeff unit="N/M/SEC">60</damping_coeff>
      <max_steer unit="DEG">0</max_steer>
      <brake_group>NONE</brake_group>
      <retractable>0</retractable>
    </contact>
    <contact type="BOGEY" name="foot_rear_left">
      <location unit="M"> <x>0.10</x> <y>-0.10</y> <z>-0.10</z> </location>
      <static_friction>0.8</static_friction>
      <dynamic_friction>0.5</dynamic_friction>
      <rolling_friction>0.5</rolling_friction>
      <spring_coeff unit="N/M">3000</spring_coeff>
      <damping_coeff unit="N/M/SEC">60</damping_coeff>
      <max_steer unit="DEG">0</max_steer>
      <brake_group>NONE</brake_group>
      <retractable>0</retractable>
    </contact>
    <contact type="BOGEY" name="foot_front_left">
      <location unit="M"> <x>-0.10</x> <y>-0.10</y> <z>-0.10</z> </location>
      <static_friction>0.8</static_friction>
      <dynamic_friction>0.5</dynamic_friction>
      <rolling_friction>0.5</rolling_friction>
      <spring_coeff unit="N/M">3000</spring_coeff>
      <damping_coeff unit="N/M/SEC">60</damping_coeff>
      <max_steer unit="DEG">0</max_steer>
      <brake_group>NONE</brake_group>
      <retractable>0</retractable>
    </contact>
    <contact type="BOGEY" name="foot_rear_right">
      <location unit="M"> <x>0.10</x> <y>0.10</y> <z>-0.10</z> </location>
      <static_friction>0.8</static_friction>
      <dynamic_friction>0.5</dynamic_friction>
      <rolling_friction>0.5</rolling_friction>
      <spring_coeff unit="N/M">3000</spring_coeff>
      <damping_coeff unit="N/M/SEC">60</damping_coeff>
      <max_steer unit="DEG">0</max_steer>
      <brake_group>NONE</brake_group>
      <retractable>0</retractable>
    </contact>
    <!-- Structure points at the rotor hubs so a vehicle that tips over or lands upside down rests on
         its arms instead of falling through the ground (and JSBSim's state going NaN below it). -->
    <contact type="STRUCTURE" name="hub_m1">
      <location unit="M"> <x>-0.1768</x> <y>0.1768</y> <z>0</z> </location>
      <static_friction>0.8</static_friction>
      <dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">3000</spring_coeff>
      <damping_coeff unit="N/M/SEC">60</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="hub_m2">
      <location unit="M"> <x>0.1768</x> <y>-0.1768</y> <z>0</z> </location>
      <static_friction>0.8</static_friction>
      <dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">3000</spring_coeff>
      <damping_coeff unit="N/M/SEC">60</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="hub_m3">
      <location unit="M"> <x>-0.1768</x> <y>-0.1768</y> <z>0</z> </location>
      <static_friction>0.8</static_friction>
      <dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">3000</spring_coeff>
      <damping_coeff unit="N/M/SEC">60</damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="hub_m4">
      <location unit="M"> <x>0.1768</x> <y>0.1768</y> <z>0</z> </location>
      <static_friction>0.8</static_friction>
      <dynamic_friction>0.5</dynamic_friction>
      <spring_coeff unit="N/M">3000</spring_coeff>
      <damping_coeff unit="N/M/SEC">60</damping_coeff>
    </contact>
  </ground_reactions>

  <external_reactions>
    <!-- Rotor thrusts, lbf. Arm 0.25 m at 45 deg: 0.1768 m along x and y. -->
    <force name="m1" frame="BODY">
      <location unit="M"> <x>-0.1768</x> <y>0.1768</y> <z>0</z> </location>
      <direction> <x>0</x> <y>0</y> <z>-1</z> </direction>
    </force>
    <force name="m2" frame="BODY">
      <location unit="M"> <x>0.1768</x> <y>-0.1768</y> <z>0</z> </location>
      <direction> <x>0</x> <y>0</y> <z>-1</z> </direction>
    </force>
    <force name="m3" frame="BODY">
      <location unit="M"> <x>-0.1768</x> <y>-0.1768</y> <z>0</z> </location>
      <direction> <x>0</x> <y>0</y> <z>-1</z> </direction>
    </force>
    <force name="m4" frame="BODY">
      <location unit="M"> <x>0.1768</x> <y>0.1768</y> <z>0</z> </location>
      <direction> <x>0</x> <y>0</y> <z>-1</z> </direction>
    </force>
    <!-- Summed rotor drag torque about body z (down), lbf*ft: positive yaws clockwise seen from above. -->
    <moment name="yaw" frame="BODY">
      <direction> <x>0</x> <y>0</y> <z>1</z> </direction>
    </moment>
  </external_reactions>

  <aerodynamics>
    <!-- Linear drag on the air-relative body velocity (wind comes in through the atmosphere model).
         Coefficients in lbf per ft/s (forces) and lbf*ft per rad/s (moments), negative = opposing;
         written from MultirotorConfig at start-up. -->
    <property value="-0.0411">aero/linear/kx-lbs_fps</property>
    <property value="-0.0411">aero/linear/ky-lbs_fps</property>
    <property value="-0.0548">aero/linear/kz-lbs_fps</property>
    <property value="0">aero/linear/kp-lbsft_rps</property>
    <property value="0">aero/linear/kq-lbsft_rps</property>
    <property value="0">aero/linear/kr-lbsft_rps</property>
    <axis name="X" frame="BODY">
      <function name="aero/force/x-linear-lbs">
        <product> <property>aero/linear/kx-lbs_fps</property> <property>velocities/u-aero-fps</property> </product>
      </function>
    </axis>
    <axis name="Y" frame="BODY">
      <function name="aero/force/y-linear-lbs">
        <product> <property>aero/linear/ky-lbs_fps</property> <property>velocities/v-aero-fps</property> </product>
      </function>
    </axis>
    <axis name="Z" frame="BODY">
      <function name="aero/force/z-linear-lbs">
        <product> <property>aero/linear/kz-lbs_fps</property> <property>velocities/w-aero-fps</property> </product>
      </function>
    </axis>
    <axis name="ROLL" frame="BODY">
      <function name="aero/moment/roll-linear-lbsft">
        <product> <property>aero/linear/kp-lbsft_rps</property> <property>velocities/p-aero-rad_sec</property> </product>
      </function>
    </axis>
    <axis name="PITCH" frame="BODY">
      <function name="aero/moment/pitch-linear-lbsft">
        <product> <property>aero/linear/kq-lbsft_rps</property> <property>velocities/q-aero-rad_sec</property> </product>
      </function>
    </axis>
    <axis name="YAW" frame="BODY">
      <function name="aero/moment/yaw-linear-lbsft">
        <product> <property>aero/linear/kr-lbsft_rps</property> <property>velocities/r-aero-rad_sec</property> </product>
      </function>
    </axis>
  </aerodynamics>
</fdm_config>
