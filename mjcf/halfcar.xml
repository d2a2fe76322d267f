<!--
  Half car for the halfcar-mj validation study.

  Structure only: every physical number below is a placeholder that
  halfcar_mj.model overwrites from VehicleParams through mujoco.MjSpec (masses,
  pitch inertia, axle positions a and b, spring and damper rates and preloads,
  tire stiffness, motor limits). Sizes marked "visual" do not enter the dynamics.
  See README.md in this folder for the parameter and units table.

  Mechanism (z up, car drives along +x):
    carrier      slide along world x at constant V_x: no force acts along x (the tires
                 push along the hub slides), and a huge armature guards the speed anyway
    chassis      child of the carrier: vertical slide "heave" and hinge "pitch" about
                 +y, so theta > 0 is nose-down (front attachment at z_s - a*sin(theta))
    hub_front/   children of the carrier on world-vertical slides at x = +a and -b: the
    hub_rear     unsprung masses (2*m_u per axle) move vertically, as in Eq 2.1
    susp_front/  spatial tendons from the chassis (at CG height, x = +a / -b in the body
    susp_rear    frame) to the hub: spring 2*k_s and damper 2*c along the tendon, so the
                 deflection is genuinely z_f - z_s + a*sin(theta) plus the second-order
                 horizontal offset a*(1 - cos(theta)), and the lever arm is a*cos(theta)
    tire_*       the tire of each axle: an affine actuator on the hub slide whose force is
                 2*k_t*(z_road - z_hub) plus the static load, z_road being the height of
                 the road heightfield under the wheel (fed every physics step). With
                 forcerange [0, inf) it can only push: the wheel leaves the road when the
                 spring would pull ("contact" tire); unclamped it is the linear model's
                 bilateral tire ("linear"). See halfcar_mj/model.py for why this replaces
                 MuJoCo's own geom-heightfield contact.
    motor_rear_* two linear motors on the rear tendon, each limited to +-F_max; positive
                 force lengthens the strut: pushes the body up and the wheel down.
-->
<mujoco model="halfcar">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicitfast">
    <flag autoreset="disable"/>
  </option>

  <default>
    <default class="halfcar">
      <joint limited="false" damping="0" armature="0"/>
      <geom contype="0" conaffinity="0" group="2"/>
      <site group="4" size="0.02"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="strut">
        <tendon width="0.015" rgba="0.9 0.6 0.1 1"/>
      </default>
      <default class="motor">
        <motor ctrllimited="true" forcelimited="true"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="carrier" childclass="halfcar">
      <joint name="carrier_x" type="slide" axis="1 0 0" armature="1e12"/>
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>

      <body name="chassis" pos="0 0 0.55">
        <joint name="heave" type="slide" axis="0 0 1"/>
        <joint name="pitch" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
        <geom name="body_shell" class="visual" type="box" size="2.0 0.8 0.15" pos="-0.15 0 0.15" rgba="0.25 0.45 0.75 1"/>
        <geom name="cabin" class="visual" type="box" size="1.0 0.7 0.25" pos="-0.3 0 0.5" rgba="0.3 0.5 0.8 0.8"/>
        <site name="cg" pos="0 0 0" size="0.04" rgba="1 0 0 1"/>
        <site name="strut_top_front" pos="1 0 0"/>
        <site name="strut_top_rear" pos="-1 0 0"/>
        <!-- The occupants' seats, at CG height (placed from VehicleParams). -->
        <site name="seat_driver" pos="0 0 0"/>
        <site name="seat_rear" pos="0 0 0"/>
      </body>

      <body name="hub_front" pos="1 0 0.30">
        <joint name="hub_front_z" type="slide" axis="0 0 1"/>
        <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
        <geom name="wheel_front" class="visual" type="cylinder" size="0.30 0.1" euler="1.5707963 0 0" rgba="0.1 0.1 0.1 1"/>
        <site name="strut_bottom_front" pos="0 0 0"/>
        <site name="hub_front" pos="0 0 0"/>
      </body>

      <body name="hub_rear" pos="-1 0 0.30">
        <joint name="hub_rear_z" type="slide" axis="0 0 1"/>
        <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
        <geom name="wheel_rear" class="visual" type="cylinder" size="0.30 0.1" euler="1.5707963 0 0" rgba="0.1 0.1 0.1 1"/>
        <site name="strut_bottom_rear" pos="0 0 0"/>
        <site name="hub_rear" pos="0 0 0"/>
      </body>
    </body>
  </worldbody>

  <tendon>
    <spatial name="susp_front" class="strut" stiffness="1" damping="1" springlength="0.25">
      <site site="strut_top_front"/>
      <site site="strut_bottom_front"/>
    </spatial>
    <spatial name="susp_rear" class="strut" stiffness="1" damping="1" springlength="0.25">
      <site site="strut_top_rear"/>
      <site site="strut_bottom_rear"/>
    </spatial>
  </tendon>

  <actuator>
    <motor name="motor_rear_left" class="motor" tendon="susp_rear" gear="1" ctrlrange="-1 1" forcerange="-1 1"/>
    <motor name="motor_rear_right" class="motor" tendon="susp_rear" gear="1" ctrlrange="-1 1" forcerange="-1 1"/>
    <!-- ctrl = road height under the wheel [m]; force = gain*ctrl + bias0 + bias1*q. -->
    <general name="tire_front" joint="hub_front_z" gainprm="1" biastype="affine" biasprm="0 -1 0"/>
    <general name="tire_rear" joint="hub_rear_z" gainprm="1" biastype="affine" biasprm="0 -1 0"/>
  </actuator>

  <sensor>
    <!-- What the car's own sensors measure (specific force, body rate). -->
    <accelerometer name="acc_cg" site="cg"/>
    <gyro name="gyro_cg" site="cg"/>
    <accelerometer name="acc_hub_rear" site="hub_rear"/>
    <!-- The ride-height preset's front hub accelerometer (halfcar_mj.sensors.RIDE_HEIGHT). -->
    <accelerometer name="acc_hub_front" site="hub_front"/>
    <!-- True values for the log. -->
    <framelinacc name="true_acc_cg" objtype="site" objname="cg"/>
    <tendonpos name="strut_length_front" tendon="susp_front"/>
    <tendonpos name="strut_length_rear" tendon="susp_rear"/>
    <actuatorfrc name="force_motor_left" actuator="motor_rear_left"/>
    <actuatorfrc name="force_motor_right" actuator="motor_rear_right"/>
    <actuatorfrc name="force_tire_front" actuator="tire_front"/>
    <actuatorfrc name="force_tire_rear" actuator="tire_rear"/>
    <!-- Body points and seats (vertical acceleration), pitch acceleration, strut rates. -->
    <framelinacc name="acc_body_front" objtype="site" objname="strut_top_front"/>
    <framelinacc name="acc_body_rear" objtype="site" objname="strut_top_rear"/>
    <framelinacc name="acc_seat_driver" objtype="site" objname="seat_driver"/>
    <framelinacc name="acc_seat_rear" objtype="site" objname="seat_rear"/>
    <frameangacc name="angacc_cg" objtype="site" objname="cg"/>
    <tendonvel name="strut_vel_front" tendon="susp_front"/>
    <tendonvel name="strut_vel_rear" tendon="susp_rear"/>
  </sensor>
</mujoco>
