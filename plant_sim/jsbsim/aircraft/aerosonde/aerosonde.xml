<?xml version="1.0"?>
<!--
  Aerosonde small UAV (13.5 kg) for JSBSim.

  Source of every aerodynamic, mass and propeller coefficient below:
    R. W. Beard and T. W. McLain, "Small Unmanned Aircraft: Theory and
    Practice", Princeton University Press, 2012, appendix E, table E.2
    (Aerosonde UAV parameters), with the force and moment model of
    chapter 4: eqs. (4.6)-(4.7) (stall blending of C_L, parabolic drag),
    (4.12)-(4.15) (lateral forces and moments), (4.18) (propeller thrust).
  Coefficients are per radian, angular rates non-dimensionalised with
  c / (2 V) (longitudinal) and b / (2 V) (lateral), as in the book; body axes
  x forward, y right, z down; surfaces in radians, the book's signs
  (positive delta_e gives a nose-down moment, positive delta_a a right-wing-down
  moment, positive delta_r a nose-left moment).

  Choices of ours, not the book's (each named where it is used):
  - The lift, drag and side force act in JSBSim's wind axes (the book uses
    stability axes: they differ by the sideslip rotation only).
  - The drag is the book's parabolic polar (4.7) with C_D_p; the linear
    C_D0 + C_D_alpha alpha of table E.2 (C_D0 = 0.03, C_D_alpha = 0.30) is
    listed for reference and not used.
  - Surface travel is +-25 deg for the normalised commands in [-1, 1].
  - Propulsion: the book's propeller law (4.18) with the book's disc
    S_prop and C_prop, as an external force along body x at the centre of
    gravity, T = 1/2 rho S_prop C_prop ((k_motor delta_t)^2 - V_a^2), held at
    T >= 0 (the motor does not brake).  The book's k_motor = 80 m/s gives a
    static thrust of 820 N, six times the weight; we use k_motor = 34 m/s
    (static thrust about the weight, no thrust above V_a = 34 m/s at full
    throttle).  delta_t is the commanded throttle through a first-order
    motor lag, which the plant integrates (plant_sim/jsbsim/plant.py) and
    writes to fcs/throttle-pos-norm.  No propeller torque and no
    engine model: the book gives none that we could cite for this airframe.
  - One point of the model: the centre of gravity, the aerodynamic
    reference point and the force points coincide.
-->
<fdm_config name="Aerosonde (Beard and McLain 2012)" version="2.0" release="ALPHA">

  <fileheader>
    <author>formation-gcs</author>
    <filecreationdate>2026-12-18</filecreationdate>
    <version>1.0</version>
    <description>Aerosonde small UAV, coefficients of Beard and McLain (2012), appendix E</description>
    <reference refID="BeardMcLain2012" author="R. W. Beard, T. W. McLain"
               title="Small Unmanned Aircraft: Theory and Practice, appendix E, table E.2" date="2012"/>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 0.55 </wingarea>          <!-- S -->
    <wingspan unit="M"> 2.8956 </wingspan>         <!-- b -->
    <chord unit="M"> 0.18994 </chord>              <!-- c -->
    <location name="AERORP" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="EYEPOINT" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
    <location name="VRP" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
  </metrics>

  <!-- J_x, J_y, J_z, J_xz of table E.2; JSBSim's default sign convention
       (the tensor holds -ixz), which the checks confirm. -->
  <mass_balance>
    <ixx unit="KG*M2"> 0.8244 </ixx>
    <iyy unit="KG*M2"> 1.135 </iyy>
    <izz unit="KG*M2"> 1.759 </izz>
    <ixz unit="KG*M2"> 0.1204 </ixz>
    <emptywt unit="KG"> 13.5 </emptywt>
    <location name="CG" unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
  </mass_balance>

  <ground_reactions/>

  <propulsion/>

  <system name="actuators">
    <!-- Normalised commands in [-1, 1] (PX4's actuator controls: roll right,
         pitch up, yaw right positive) to the book's surface angles. -->
    <property value="0">fcs/roll-cmd-norm</property>
    <property value="0">fcs/pitch-cmd-norm</property>
    <property value="0">fcs/yaw-cmd-norm</property>
    <!-- Throttle delta_t in [0, 1] after the motor lag, which the plant
         integrates (plant_sim/jsbsim/plant.py) and writes here. -->
    <property value="0">fcs/throttle-pos-norm</property>
    <property value="0.4363">fcs/surface-max-rad</property>       <!-- 25 deg, ours -->
    <channel name="surfaces">
      <fcs_function name="fcs/aileron-rad">
        <function><product>
          <property>fcs/surface-max-rad</property>
          <min><value>1</value><max><value>-1</value><property>fcs/roll-cmd-norm</property></max></min>
        </product></function>
      </fcs_function>
      <fcs_function name="fcs/elevator-rad">
        <function><product>
          <value>-1</value>
          <property>fcs/surface-max-rad</property>
          <min><value>1</value><max><value>-1</value><property>fcs/pitch-cmd-norm</property></max></min>
        </product></function>
      </fcs_function>
      <fcs_function name="fcs/rudder-rad">
        <function><product>
          <value>-1</value>
          <property>fcs/surface-max-rad</property>
          <min><value>1</value><max><value>-1</value><property>fcs/yaw-cmd-norm</property></max></min>
        </product></function>
      </fcs_function>
    </channel>
  </system>

  <!-- Table E.2 as properties, so that software reads the airframe from the
       model itself. -->
  <aerodynamics>
    <property value="0.28">aero/coef/C_L_0</property>
    <property value="3.45">aero/coef/C_L_alpha</property>
    <property value="0.0">aero/coef/C_L_q</property>
    <property value="-0.36">aero/coef/C_L_delta_e</property>
    <property value="0.03">aero/coef/C_D_0</property>            <!-- linear drag, not used -->
    <property value="0.30">aero/coef/C_D_alpha</property>        <!-- linear drag, not used -->
    <property value="0.0437">aero/coef/C_D_p</property>
    <property value="0.0">aero/coef/C_D_q</property>
    <property value="0.0">aero/coef/C_D_delta_e</property>
    <property value="0.9">aero/coef/e</property>                  <!-- Oswald efficiency -->
    <property value="50">aero/coef/M</property>                   <!-- stall blending rate -->
    <property value="0.4712">aero/coef/alpha_0</property>         <!-- stall angle, rad -->
    <property value="-0.02338">aero/coef/C_m_0</property>
    <property value="-0.38">aero/coef/C_m_alpha</property>
    <property value="-3.6">aero/coef/C_m_q</property>
    <property value="-0.5">aero/coef/C_m_delta_e</property>
    <property value="0.0">aero/coef/C_Y_0</property>
    <property value="-0.98">aero/coef/C_Y_beta</property>
    <property value="0.0">aero/coef/C_Y_p</property>
    <property value="0.0">aero/coef/C_Y_r</property>
    <property value="0.0">aero/coef/C_Y_delta_a</property>
    <property value="-0.17">aero/coef/C_Y_delta_r</property>
    <property value="0.0">aero/coef/C_ell_0</property>
    <property value="-0.12">aero/coef/C_ell_beta</property>
    <property value="-0.26">aero/coef/C_ell_p</property>
    <property value="0.14">aero/coef/C_ell_r</property>
    <property value="0.08">aero/coef/C_ell_delta_a</property>
    <property value="0.105">aero/coef/C_ell_delta_r</property>
    <property value="0.0">aero/coef/C_n_0</property>
    <property value="0.25">aero/coef/C_n_beta</property>
    <property value="0.022">aero/coef/C_n_p</property>
    <property value="-0.35">aero/coef/C_n_r</property>
    <property value="0.06">aero/coef/C_n_delta_a</property>
    <property value="-0.032">aero/coef/C_n_delta_r</property>
    <property value="0.2027">aero/coef/S_prop_m2</property>
    <property value="1.0">aero/coef/C_prop</property>
    <property value="34.0">aero/coef/k_motor_mps</property>      <!-- ours; the book's is 80 -->

    <!-- Linear lift C_L0 + C_L_alpha alpha, used in (4.6) and in the polar (4.7). -->
    <function name="aero/linear-lift-coefficient">
      <sum>
        <property>aero/coef/C_L_0</property>
        <product><property>aero/coef/C_L_alpha</property><property>aero/alpha-rad</property></product>
      </sum>
    </function>
    <!-- Blending function sigma(alpha), eq. (4.10). -->
    <function name="aero/stall-blend">
      <quotient>
        <sum>
          <value>1</value>
          <exp><product><value>-1</value><property>aero/coef/M</property>
            <difference><property>aero/alpha-rad</property><property>aero/coef/alpha_0</property></difference></product></exp>
          <exp><product><property>aero/coef/M</property>
            <sum><property>aero/alpha-rad</property><property>aero/coef/alpha_0</property></sum></product></exp>
        </sum>
        <product>
          <sum><value>1</value>
            <exp><product><value>-1</value><property>aero/coef/M</property>
              <difference><property>aero/alpha-rad</property><property>aero/coef/alpha_0</property></difference></product></exp>
          </sum>
          <sum><value>1</value>
            <exp><product><property>aero/coef/M</property>
              <sum><property>aero/alpha-rad</property><property>aero/coef/alpha_0</property></sum></product></exp>
          </sum>
        </product>
      </quotient>
    </function>
    <!-- C_L(alpha) = (1 - sigma)(C_L0 + C_L_alpha alpha) + sigma 2 sign(alpha) sin^2(alpha) cos(alpha), eq. (4.9). -->
    <function name="aero/lift-coefficient-alpha">
      <sum>
        <product>
          <difference><value>1</value><property>aero/stall-blend</property></difference>
          <property>aero/linear-lift-coefficient</property>
        </product>
        <product>
          <property>aero/stall-blend</property>
          <value>2</value>
          <sign><property>aero/alpha-rad</property></sign>
          <pow><sin><property>aero/alpha-rad</property></sin><value>2</value></pow>
          <cos><property>aero/alpha-rad</property></cos>
        </product>
      </sum>
    </function>
    <!-- C_D(alpha) = C_D_p + (C_L0 + C_L_alpha alpha)^2 / (pi e b^2 / S), eq. (4.11). -->
    <function name="aero/drag-coefficient-alpha">
      <sum>
        <property>aero/coef/C_D_p</property>
        <quotient>
          <pow><property>aero/linear-lift-coefficient</property><value>2</value></pow>
          <product>
            <pi/>
            <property>aero/coef/e</property>
            <quotient>
              <pow><property>metrics/bw-ft</property><value>2</value></pow>
              <property>metrics/Sw-sqft</property>
            </quotient>
          </product>
        </quotient>
      </sum>
    </function>

    <axis name="LIFT">
      <function name="aero/force/lift">
        <description>Lift, eq. (4.6): qbar S (C_L(alpha) + C_L_q c/(2V) q + C_L_delta_e delta_e)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <sum>
            <property>aero/lift-coefficient-alpha</property>
            <product><property>aero/coef/C_L_q</property><property>aero/ci2vel</property><property>velocities/q-aero-rad_sec</property></product>
            <product><property>aero/coef/C_L_delta_e</property><property>fcs/elevator-rad</property></product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="DRAG">
      <function name="aero/force/drag">
        <description>Drag, eq. (4.6): qbar S (C_D(alpha) + C_D_q c/(2V) q + C_D_delta_e |delta_e|)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <sum>
            <property>aero/drag-coefficient-alpha</property>
            <product><property>aero/coef/C_D_q</property><property>aero/ci2vel</property><property>velocities/q-aero-rad_sec</property></product>
            <product><property>aero/coef/C_D_delta_e</property><abs><property>fcs/elevator-rad</property></abs></product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/force/side">
        <description>Side force, eq. (4.14)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <sum>
            <property>aero/coef/C_Y_0</property>
            <product><property>aero/coef/C_Y_beta</property><property>aero/beta-rad</property></product>
            <product><property>aero/coef/C_Y_p</property><property>aero/bi2vel</property><property>velocities/p-aero-rad_sec</property></product>
            <product><property>aero/coef/C_Y_r</property><property>aero/bi2vel</property><property>velocities/r-aero-rad_sec</property></product>
            <product><property>aero/coef/C_Y_delta_a</property><property>fcs/aileron-rad</property></product>
            <product><property>aero/coef/C_Y_delta_r</property><property>fcs/rudder-rad</property></product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/moment/roll">
        <description>Rolling moment, eq. (4.15)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <sum>
            <property>aero/coef/C_ell_0</property>
            <product><property>aero/coef/C_ell_beta</property><property>aero/beta-rad</property></product>
            <product><property>aero/coef/C_ell_p</property><property>aero/bi2vel</property><property>velocities/p-aero-rad_sec</property></product>
            <product><property>aero/coef/C_ell_r</property><property>aero/bi2vel</property><property>velocities/r-aero-rad_sec</property></product>
            <product><property>aero/coef/C_ell_delta_a</property><property>fcs/aileron-rad</property></product>
            <product><property>aero/coef/C_ell_delta_r</property><property>fcs/rudder-rad</property></product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/moment/pitch">
        <description>Pitching moment, eq. (4.5): qbar S c (C_m0 + C_m_alpha alpha + C_m_q c/(2V) q + C_m_delta_e delta_e)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/cbarw-ft</property>
          <sum>
            <property>aero/coef/C_m_0</property>
            <product><property>aero/coef/C_m_alpha</property><property>aero/alpha-rad</property></product>
            <product><property>aero/coef/C_m_q</property><property>aero/ci2vel</property><property>velocities/q-aero-rad_sec</property></product>
            <product><property>aero/coef/C_m_delta_e</property><property>fcs/elevator-rad</property></product>
          </sum>
        </product>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/moment/yaw">
        <description>Yawing moment, eq. (4.15)</description>
        <product>
          <property>aero/qbar-psf</property>
          <property>metrics/Sw-sqft</property>
          <property>metrics/bw-ft</property>
          <sum>
            <property>aero/coef/C_n_0</property>
            <product><property>aero/coef/C_n_beta</property><property>aero/beta-rad</property></product>
            <product><property>aero/coef/C_n_p</property><property>aero/bi2vel</property><property>velocities/p-aero-rad_sec</property></product>
            <product><property>aero/coef/C_n_r</property><property>aero/bi2vel</property><property>velocities/r-aero-rad_sec</property></product>
            <product><property>aero/coef/C_n_delta_a</property><property>fcs/aileron-rad</property></product>
            <product><property>aero/coef/C_n_delta_r</property><property>fcs/rudder-rad</property></product>
          </sum>
        </product>
      </function>
    </axis>
  </aerodynamics>

  <external_reactions>
    <!-- Disturbance: a force at the centre of gravity in the local NED frame,
         one component per force, set in lbf through
         external_reactions/disturbance-{north,east,down}/magnitude. -->
    <force name="disturbance-north" frame="LOCAL">
      <location unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
      <direction> <x> 1 </x> <y> 0 </y> <z> 0 </z> </direction>
    </force>
    <force name="disturbance-east" frame="LOCAL">
      <location unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
      <direction> <x> 0 </x> <y> 1 </y> <z> 0 </z> </direction>
    </force>
    <force name="disturbance-down" frame="LOCAL">
      <location unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
      <direction> <x> 0 </x> <y> 0 </y> <z> 1 </z> </direction>
    </force>

    <!-- Propeller thrust, eq. (4.18), along body x at the centre of gravity, lbf:
         1/2 rho S_prop C_prop ((k_motor delta_t)^2 - V_a^2), held >= 0.
         English units inside JSBSim: rho slug/ft^3, areas ft^2, speeds ft/s. -->
    <force name="thrust" frame="BODY">
      <function>
        <max>
          <value>0</value>
          <product>
            <value>0.5</value>
            <property>atmosphere/rho-slugs_ft3</property>
            <property>aero/coef/S_prop_m2</property>
            <value>10.763910</value>  <!-- ft^2 per m^2 -->
            <property>aero/coef/C_prop</property>
            <difference>
              <pow>
                <product>
                  <property>aero/coef/k_motor_mps</property>
                  <value>3.280840</value>  <!-- ft per m -->
                  <property>fcs/throttle-pos-norm</property>
                </product>
                <value>2</value>
              </pow>
              <pow><property>velocities/vt-fps</property><value>2</value></pow>
            </difference>
          </product>
        </max>
      </function>
      <location unit="M"> <x> 0 </x> <y> 0 </y> <z> 0 </z> </location>
      <direction> <x> 1 </x> <y> 0 </y> <z> 0 </z> </direction>
    </force>
  </external_reactions>

</fdm_config>
