<mujoco model="talos">
  <!-- PAL Robotics TALOS, mesh-free, derived from MuJoCo Menagerie's pal_talos (talos.xml +
       talos_motor.xml, Apache-2.0; LICENSE beside this file). Every change is listed in README.md
       beside this file. Bodies, joint axes/ranges, inertials and motor torque limits are the
       Menagerie values; meshes are gone (primitives below are for viewing, only the sole boxes
       collide); the gripper's 12 joints are welded; armature 0.1 kg m^2 on every joint
       (rotor inertia 1e-5 kg m^2 x gear ratio 100^2, the figures of example-robot-data's
       talos.srdf). Joint damping and frictionloss are 0: the simulator's actuator model adds
       friction, and the controller's model must not see it. -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>
  <default>
    <default class="talos">
      <joint type="hinge" damping="0" frictionloss="0" armature="0.1" limited="true"/>
      <geom contype="0" conaffinity="0" density="0" rgba=".85 .85 .88 1"/>
      <default class="sole">
        <!-- TALOS sole, 0.205 x 0.122 m, 0.107 m below the ankle roll axis (talos.srdf) -->
        <geom type="box" size="0.1025 0.061 0.005" pos="0 0 -0.102" contype="1" conaffinity="0"
              condim="3" friction="1 0.02 0.001" rgba=".3 .3 .35 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" contype="0" conaffinity="1" rgba=".8 .8 .8 1" friction="1 0.02 0.001"/>
    <body name="base_link" pos="0 0 1.02" childclass="talos">
      <freejoint name="reference"/>
      <inertial pos="-0.05709419 0.00153054 -0.0762521" mass="15.36284"
        fullinertia="0.20105075811 0.08411496729 0.2318908414 0.00023244734 0.0040167728 -0.00087206649"/>
      <geom type="box" size="0.08 0.12 0.07" pos="-0.04 0 -0.08"/>
      <body name="torso_1_link" pos="0 0 0.0722">
        <inertial pos="0.00078223 3.528e-05 -0.0178246" quat="0.703744 0.704233 0.0663452 -0.0663278" mass="2.29466" diaginertia="0.00639091 0.00622386 0.00410256"/>
        <joint name="torso_1_joint" axis="0 0 1" range="-1.25664 1.25664"/>
        <body name="torso_2_link">
          <inertial pos="-0.0463 -0.000989647 0.145241" quat="0.704021 0.708473 0.0363665 -0.0331367" mass="16.984" diaginertia="0.444971 0.320913 0.299991"/>
          <joint name="torso_2_joint" axis="0 1 0" range="-0.226893 0.733038"/>
          <geom type="box" size="0.1 0.13 0.14" pos="-0.05 0 0.15"/>
          <body name="head_1_link" pos="0 0 0.316">
            <inertial pos="-0.00157211 -0.00157919 0.0217577" quat="0.679576 0.71147 -0.126684 0.126246" mass="0.73746" diaginertia="0.0022809 0.00202202 0.00110971"/>
            <joint name="head_1_joint" axis="0 1 0" range="-0.20944 0.785398"/>
            <body name="head_2_link">
              <inertial pos="0.0108233 0.000630364 0.142045" quat="0.584927 -0.0294601 -0.0201927 0.810299" mass="1.46795" diaginertia="0.0110721 0.0109715 0.00581517"/>
              <joint name="head_2_joint" axis="0 0 1" range="-1.309 1.309"/>
              <geom type="sphere" size="0.1" pos="0.01 0 0.13"/>
            </body>
          </body>
          <body name="arm_left_1_link" pos="0 0.1575 0.232">
            <inertial pos="-0.0002762 0.100602 0.0443742" quat="0.509187 0.520076 -0.492016 0.477671" mass="2.71457" diaginertia="0.0135919 0.012374 0.00418528"/>
            <joint name="arm_left_1_joint" axis="0 0 1" range="-1.5708 0.785398"/>
            <body name="arm_left_2_link" pos="0.00493 0.1365 0.04673">
              <inertial pos="0.0143883 0.00092938 -0.0868427" quat="0.981914 0.00964503 0.164999 0.0923476" mass="2.42509" diaginertia="0.0140925 0.0138001 0.00368288"/>
              <joint name="arm_left_2_joint" axis="1 0 0" range="0.00872665 2.87107"/>
              <body name="arm_left_3_link">
                <inertial pos="0.0136084 0.0124162 -0.2499" quat="0.991718 0.0691072 -0.105592 -0.0238848" mass="2.20874" diaginertia="0.00735601 0.00699198 0.0036592"/>
                <joint name="arm_left_3_joint" axis="0 0 1" range="-2.42601 2.42601"/>
                <geom type="capsule" size="0.05" fromto="0 0 -0.03 0.02 0 -0.25"/>
                <body name="arm_left_4_link" pos="0.02 0 -0.2782">
                  <inertial pos="-0.00810404 -0.0194433 -0.0332924" quat="0.428586 -0.11894 0.057285 0.893804" mass="0.815675" diaginertia="0.00326211 0.002924 0.00111543"/>
                  <joint name="arm_left_4_joint" axis="0 1 0" range="-2.23402 -0.00349066"/>
                  <geom type="capsule" size="0.04" fromto="0 0 0 -0.02 0 -0.24"/>
                  <body name="arm_left_5_link" pos="-0.02 0 -0.2643">
                    <inertial pos="-6e-05 0.003262 0.079625" quat="0.711712 -0.019748 0.0131536 0.70207" mass="1.87792" diaginertia="0.004373 0.003495 0.002278"/>
                    <joint name="arm_left_5_joint" axis="0 0 1" range="-2.51327 2.51327"/>
                    <body name="arm_left_6_link">
                      <inertial pos="2.1e-05 -0.001965 -0.000591" quat="0.0104356 0.706678 0.0122672 0.707352" mass="0.40931" diaginertia="0.000154 0.000141 0.000107"/>
                      <joint name="arm_left_6_joint" axis="1 0 0" range="-1.37008 1.37008"/>
                      <body name="arm_left_7_link">
                        <inertial pos="0.00215393 0.00361697 -0.0837948" quat="0.966304 0.0192407 0.0500561 -0.251755" mass="1.04198" diaginertia="0.00273016 0.00272405 0.0010495"/>
                        <joint name="arm_left_7_joint" axis="0 1 0" range="-0.680678 0.680678"/>
                        <geom type="cylinder" size="0.0225 0.00785" pos="0 0 -0.051"/>
                        <geom type="box" size="0.04 0.04 0.05" pos="0 0 -0.13" rgba="1 .5 0 1"/>
                        <site name="left_hand" pos="0 0 -0.092475" size="0.01"/>
                        <!-- gripper: welded (its joints dropped), inertials kept -->
                        <body name="gripper_left_motor_double_link" pos="0 0.02025 -0.122475">
                          <inertial pos="0.019654 0.018572 -0.011998" quat="0.434706 0.588708 -0.0217956 0.68116" mass="0.134356" diaginertia="0.000272 0.000221 8e-05"/>
                        </body>
                        <body name="gripper_left_inner_double_link" pos="0 0.00525 -0.148455">
                          <inertial pos="-0.013283 0.036852 -0.023153" quat="0.312568 0.633813 0.365244 0.605953" mass="0.087986" diaginertia="0.000144 8.89999e-05 7.4e-05"/>
                          <body name="gripper_left_fingertip_1_link" pos="0.032 0.04589 -0.06553">
                            <inertial pos="0 0.004604 -0.002537" quat="0.70316 -0.074603 0.074603 0.70316" mass="0.026301" diaginertia="8.99999e-06 8e-06 2e-06"/>
                          </body>
                          <body name="gripper_left_fingertip_2_link" pos="-0.032 0.04589 -0.06553">
                            <inertial pos="0 0.004604 -0.002537" quat="0.70316 -0.074603 0.074603 0.70316" mass="0.026301" diaginertia="8.99999e-06 8e-06 2e-06"/>
                          </body>
                        </body>
                        <body name="gripper_left_motor_single_link" pos="0 -0.02025 -0.122475">
                          <inertial pos="0.025237 -0.011231 -0.008158" quat="-0.429079 0.588757 0.0530926 0.682962" mass="0.107923" diaginertia="0.000171 0.000142 5.1e-05"/>
                        </body>
                        <body name="gripper_left_inner_single_link" pos="0 -0.00525 -0.148455">
                          <inertial pos="0 -0.034565 -0.021412" quat="0.672196 -0.216723 0.212111 0.67542" mass="0.047177" diaginertia="4.3e-05 4.2e-05 1.1e-05"/>
                          <body name="gripper_left_fingertip_3_link" pos="0 -0.04589 -0.06553" quat="0 0 0 1">
                            <inertial pos="0 0.004604 -0.002537" quat="0.70316 -0.074603 0.074603 0.70316" mass="0.026301" diaginertia="8.99999e-06 8e-06 2e-06"/>
                          </body>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
          <body name="arm_right_1_link" pos="0 -0.1575 0.232">
            <inertial pos="-0.0002762 -0.100602 0.0443742" quat="0.520076 0.509187 -0.477671 0.492016" mass="2.71457" diaginertia="0.0135919 0.012374 0.00418528"/>
            <joint name="arm_right_1_joint" axis="0 0 1" range="-0.785398 1.5708"/>
            <body name="arm_right_2_link" pos="0.00493 -0.1365 0.04673">
              <inertial pos="0.0143883 -0.00092938 -0.0868427" quat="0.981914 -0.00964503 0.164999 -0.0923476" mass="2.42509" diaginertia="0.0140925 0.0138001 0.00368288"/>
              <joint name="arm_right_2_joint" axis="1 0 0" range="-2.87107 -0.00872665"/>
              <body name="arm_right_3_link">
                <inertial pos="0.0136084 -0.0124162 -0.2499" quat="0.991718 -0.0691072 -0.105592 0.0238848" mass="2.20874" diaginertia="0.00735601 0.00699198 0.0036592"/>
                <joint name="arm_right_3_joint" axis="0 0 1" range="-2.42601 2.42601"/>
                <geom type="capsule" size="0.05" fromto="0 0 -0.03 0.02 0 -0.25"/>
                <body name="arm_right_4_link" pos="0.02 0 -0.2782">
                  <inertial pos="-0.00810404 -0.0194433 -0.0332924" quat="0.428586 -0.11894 0.057285 0.893804" mass="0.815675" diaginertia="0.00326211 0.002924 0.00111543"/>
                  <joint name="arm_right_4_joint" axis="0 1 0" range="-2.23402 -0.00349066"/>
                  <geom type="capsule" size="0.04" fromto="0 0 0 -0.02 0 -0.24"/>
                  <body name="arm_right_5_link" pos="-0.02 0 -0.2643">
                    <inertial pos="-6e-05 -0.003262 0.079625" quat="0.70207 0.0131536 -0.019748 0.711712" mass="1.87792" diaginertia="0.004373 0.003495 0.002278"/>
                    <joint name="arm_right_5_joint" axis="0 0 1" range="-2.51327 2.51327"/>
                    <body name="arm_right_6_link">
                      <inertial pos="2.1e-05 0.001965 -0.000591" quat="-0.0104356 0.706678 -0.0122672 0.707352" mass="0.40931" diaginertia="0.000154 0.000141 0.000107"/>
                      <joint name="arm_right_6_joint" axis="1 0 0" range="-1.37008 1.37008"/>
                      <body name="arm_right_7_link">
                        <inertial pos="0.0023011 -0.00361697 -0.0837948" quat="0.927123 -0.0149278 0.0465372 0.371557" mass="1.04198" diaginertia="0.00273231 0.00271796 0.00105208"/>
                        <joint name="arm_right_7_joint" axis="0 1 0" range="-0.680678 0.680678"/>
                        <geom type="cylinder" size="0.0225 0.00785" pos="0 0 -0.051"/>
                        <geom type="box" size="0.04 0.04 0.05" pos="0 0 -0.13" rgba="1 .5 0 1"/>
                        <site name="right_hand" pos="0 0 -0.092475" size="0.01"/>
                        <!-- gripper: welded (its joints dropped), inertials kept -->
                        <body name="gripper_right_motor_double_link" pos="0 -0.02025 -0.122475" quat="0 0 0 -1">
                          <inertial pos="0.019654 0.018572 -0.011998" quat="0.434706 0.588708 -0.0217956 0.68116" mass="0.134356" diaginertia="0.000272 0.000221 8e-05"/>
                        </body>
                        <body name="gripper_right_inner_double_link" pos="0 -0.00525 -0.148455" quat="0 0 0 -1">
                          <inertial pos="-0.013283 0.036852 -0.023153" quat="0.312568 0.633813 0.365244 0.605953" mass="0.087986" diaginertia="0.000144 8.89999e-05 7.4e-05"/>
                          <body name="gripper_right_fingertip_1_link" pos="0.032 0.04589 -0.06553">
                            <inertial pos="0 0.004604 -0.002537" quat="0.70316 -0.074603 0.074603 0.70316" mass="0.026301" diaginertia="8.99999e-06 8e-06 2e-06"/>
                          </body>
                          <body name="gripper_right_fingertip_2_link" pos="-0.032 0.04589 -0.06553">
                            <inertial pos="0 0.004604 -0.002537" quat="0.70316 -0.074603 0.074603 0.70316" mass="0.026301" diaginertia="8.99999e-06 8e-06 2e-06"/>
                          </body>
                        </body>
                        <body name="gripper_right_motor_single_link" pos="0 0.02025 -0.122475" quat="0 0 0 -1">
                          <inertial pos="0.025237 -0.011231 -0.008158" quat="-0.429079 0.588757 0.0530926 0.682962" mass="0.107923" diaginertia="0.000171 0.000142 5.1e-05"/>
                        </body>
                        <body name="gripper_right_inner_single_link" pos="0 0.00525 -0.148455" quat="0 0 0 -1">
                          <inertial pos="0 -0.034565 -0.021412" quat="0.672196 -0.216723 0.212111 0.67542" mass="0.047177" diaginertia="4.3e-05 4.2e-05 1.1e-05"/>
                          <body name="gripper_right_fingertip_3_link" pos="0 -0.04589 -0.06553" quat="0 0 0 1">
                            <inertial pos="0 0.004604 -0.002537" quat="0.70316 -0.074603 0.074603 0.70316" mass="0.026301" diaginertia="8.99999e-06 8e-06 2e-06"/>
                          </body>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="leg_left_1_link" pos="-0.02 0.085 -0.27105">
        <inertial pos="0.0847284 -0.109974 0.017059" quat="0.522748 0.852371 -0.00673577 0.012351" mass="2.23501" diaginertia="0.0105013 0.0076913 0.00473271"/>
        <joint name="leg_left_1_joint" axis="0 0 1" range="-0.349066 1.5708"/>
        <body name="leg_left_2_link">
          <inertial pos="-0.00704703 0.0259266 0.00273385" quat="0.712294 0.701399 -0.00472331 -0.0255805" mass="1.49095" diaginertia="0.00497732 0.00474343 0.00189918"/>
          <joint name="leg_left_2_joint" axis="1 0 0" range="-0.5236 0.5236"/>
          <body name="leg_left_3_link">
            <inertial pos="0.0058523 0.0636967 -0.183396" quat="0.995121 -0.0974306 -0.00559068 0.0145098" mass="6.23987" diaginertia="0.153409 0.140791 0.0256712"/>
            <joint name="leg_left_3_joint" axis="0 1 0" range="-2.095 0.7"/>
            <geom type="capsule" size="0.07" fromto="0 0 -0.04 0 0 -0.34"/>
            <body name="leg_left_4_link" pos="0 0 -0.38">
              <inertial pos="0.0131772 0.0291751 -0.115946" quat="0.999357 0.00773677 -0.0135107 0.0322952" mass="3.75995" diaginertia="0.0429266 0.0359662 0.013621"/>
              <joint name="leg_left_4_joint" axis="0 1 0" range="0 2.618"/>
              <geom type="capsule" size="0.06" fromto="0 0 -0.03 0 0 -0.29"/>
              <body name="leg_left_5_link" pos="0 0 -0.325">
                <inertial pos="-0.0140084 0.0418006 0.0382019" quat="0.94386 -0.249123 0.00319491 0.216924" mass="1.29096" diaginertia="0.0118206 0.010046 0.00352112"/>
                <joint name="leg_left_5_joint" axis="0 1 0" range="-1.27 0.68"/>
                <body name="leg_left_6_link">
                  <inertial pos="-0.0201699 -0.000510665 -0.0602836" quat="0.343485 0.610901 0.618186 0.3559" mass="1.61177" diaginertia="0.00773279 0.006503 0.00387932"/>
                  <joint name="leg_left_6_joint" axis="1 0 0" range="-0.5236 0.5236"/>
                  <geom type="box" size="0.04 0.04 0.045" pos="0 0 -0.05"/>
                  <geom name="left_sole" class="sole"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="leg_right_1_link" pos="-0.02 -0.085 -0.27105">
        <inertial pos="0.0847284 -0.109974 0.017059" quat="0.522748 0.852371 -0.00673577 0.012351" mass="2.23501" diaginertia="0.0105013 0.0076913 0.00473271"/>
        <joint name="leg_right_1_joint" axis="0 0 1" range="-1.5708 0.349066"/>
        <body name="leg_right_2_link">
          <inertial pos="-0.00704703 -0.0259266 0.00273385" quat="0.701399 0.712294 0.0255805 0.00472331" mass="1.49095" diaginertia="0.00497732 0.00474343 0.00189918"/>
          <joint name="leg_right_2_joint" axis="1 0 0" range="-0.5236 0.5236"/>
          <body name="leg_right_3_link">
            <inertial pos="0.0058523 -0.0636967 -0.183396" quat="0.995121 0.0974306 -0.00559068 -0.0145098" mass="6.23987" diaginertia="0.153409 0.140791 0.0256712"/>
            <joint name="leg_right_3_joint" axis="0 1 0" range="-2.095 0.7"/>
            <geom type="capsule" size="0.07" fromto="0 0 -0.04 0 0 -0.34"/>
            <body name="leg_right_4_link" pos="0 0 -0.38">
              <inertial pos="0.0131772 -0.0291751 -0.115946" quat="0.999357 -0.00773677 -0.0135107 -0.0322952" mass="3.75995" diaginertia="0.0429266 0.0359662 0.013621"/>
              <joint name="leg_right_4_joint" axis="0 1 0" range="0 2.618"/>
              <geom type="capsule" size="0.06" fromto="0 0 -0.03 0 0 -0.29"/>
              <body name="leg_right_5_link" pos="0 0 -0.325">
                <inertial pos="-0.0140084 -0.0418006 0.0382019" quat="0.94386 0.249123 0.00319491 -0.216924" mass="1.29096" diaginertia="0.0118206 0.010046 0.00352112"/>
                <joint name="leg_right_5_joint" axis="0 1 0" range="-1.27 0.68"/>
                <body name="leg_right_6_link">
                  <inertial pos="-0.0201699 0.000510665 -0.0602836" quat="0.3559 0.618186 0.610901 0.343485" mass="1.61177" diaginertia="0.00773279 0.006503 0.00387932"/>
                  <joint name="leg_right_6_joint" axis="1 0 0" range="-0.5236 0.5236"/>
                  <geom type="box" size="0.04 0.04 0.045" pos="0 0 -0.05"/>
                  <geom name="right_sole" class="sole"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- talos_motor.xml's torque motors, less the two gripper motors (welded) -->
  <actuator>
    <motor name="torso_1_joint" joint="torso_1_joint" ctrlrange="-200 200"/>
    <motor name="torso_2_joint" joint="torso_2_joint" ctrlrange="-200 200"/>
    <motor name="head_1_joint" joint="head_1_joint" ctrlrange="-8 8"/>
    <motor name="head_2_joint" joint="head_2_joint" ctrlrange="-4 4"/>
    <motor name="arm_left_1_joint" joint="arm_left_1_joint" ctrlrange="-100 100"/>
    <motor name="arm_left_2_joint" joint="arm_left_2_joint" ctrlrange="-100 100"/>
    <motor name="arm_left_3_joint" joint="arm_left_3_joint" ctrlrange="-70 70"/>
    <motor name="arm_left_4_joint" joint="arm_left_4_joint" ctrlrange="-70 70"/>
    <motor name="arm_left_5_joint" joint="arm_left_5_joint" ctrlrange="-20 20"/>
    <motor name="arm_left_6_joint" joint="arm_left_6_joint" ctrlrange="-8 8"/>
    <motor name="arm_left_7_joint" joint="arm_left_7_joint" ctrlrange="-8 8"/>
    <motor name="arm_right_1_joint" joint="arm_right_1_joint" ctrlrange="-100 100"/>
    <motor name="arm_right_2_joint" joint="arm_right_2_joint" ctrlrange="-100 100"/>
    <motor name="arm_right_3_joint" joint="arm_right_3_joint" ctrlrange="-70 70"/>
    <motor name="arm_right_4_joint" joint="arm_right_4_joint" ctrlrange="-70 70"/>
    <motor name="arm_right_5_joint" joint="arm_right_5_joint" ctrlrange="-20 20"/>
    <motor name="arm_right_6_joint" joint="arm_right_6_joint" ctrlrange="-8 8"/>
    <motor name="arm_right_7_joint" joint="arm_right_7_joint" ctrlrange="-8 8"/>
    <motor name="leg_left_1_joint" joint="leg_left_1_joint" ctrlrange="-100 100"/>
    <motor name="leg_left_2_joint" joint="leg_left_2_joint" ctrlrange="-160 160"/>
    <motor name="leg_left_3_joint" joint="leg_left_3_joint" ctrlrange="-160 160"/>
    <motor name="leg_left_4_joint" joint="leg_left_4_joint" ctrlrange="-400 400"/>
    <motor name="leg_left_5_joint" joint="leg_left_5_joint" ctrlrange="-160 160"/>
    <motor name="leg_left_6_joint" joint="leg_left_6_joint" ctrlrange="-100 100"/>
    <motor name="leg_right_1_joint" joint="leg_right_1_joint" ctrlrange="-100 100"/>
    <motor name="leg_right_2_joint" joint="leg_right_2_joint" ctrlrange="-160 160"/>
    <motor name="leg_right_3_joint" joint="leg_right_3_joint" ctrlrange="-160 160"/>
    <motor name="leg_right_4_joint" joint="leg_right_4_joint" ctrlrange="-400 400"/>
    <motor name="leg_right_5_joint" joint="leg_right_5_joint" ctrlrange="-160 160"/>
    <motor name="leg_right_6_joint" joint="leg_right_6_joint" ctrlrange="-100 100"/>
  </actuator>
</mujoco>
