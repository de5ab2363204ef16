<?xml version="1.0" encoding="UTF-8"?>
<!-- SROS2 access control of the SEA knee bench: which node may publish, subscribe,
     serve and call what.  Anything not listed is denied (ROS_SECURITY_STRATEGY=Enforce).
     Build the keystore from it: see security/README.md.  Topic and service names are
     relative to the namespace "/" (sea/motor/command is /sea/motor/command);
     ~/name is a node's own service. -->
<policy version="0.2.0">
  <enclaves>
    <!-- The simulated bench (stands in for the DAQ bridge on the real bench). -->
    <enclave path="/sea_bench/plant_sim">
      <profiles>
        <profile ns="/" node="plant_sim">
          <topics publish="ALLOW">
            <topic>sea/raw/sensors</topic>
            <topic>clock</topic>
            <topic>sea/plant/truth</topic>
            <topic>sea/plant/description</topic>
            <topic>diagnostics</topic>
            <topic>rosout</topic>
            <topic>parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>sea/raw/command</topic>
            <topic>sea/external_torque</topic>
            <topic>sea/ground_reaction</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
            <service>~/get_type_description</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <!-- The only writer of the amplifier set point; the only server of the reset. -->
    <enclave path="/sea_bench/hw_driver">
      <profiles>
        <profile ns="/" node="hw_driver">
          <topics publish="ALLOW">
            <topic>sea/raw/command</topic>
            <topic>sea/joint_states</topic>
            <topic>sea/spring/wrench</topic>
            <topic>sea/load_cell/wrench</topic>
            <topic>sea/pressure/a</topic>
            <topic>sea/pressure/b</topic>
            <topic>sea/motor/current</topic>
            <topic>diagnostics</topic>
            <topic>sea/driver/description</topic>
            <topic>rosout</topic>
            <topic>parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>sea/raw/sensors</topic>
            <topic>sea/motor/command</topic>
            <topic>sea/controller/description</topic>
            <topic>clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>sea/driver/reset</service>
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
            <service>~/get_type_description</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <!-- Owns sea/motor/command (the driver's command_owner). -->
    <enclave path="/sea_bench/torque_controller">
      <profiles>
        <profile ns="/" node="torque_controller">
          <topics publish="ALLOW">
            <topic>sea/motor/command</topic>
            <topic>sea/controller/description</topic>
            <topic>diagnostics</topic>
            <topic>rosout</topic>
            <topic>parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>sea/torque_reference</topic>
            <topic>sea/joint_states</topic>
            <topic>sea/spring/wrench</topic>
            <topic>sea/load_cell/wrench</topic>
            <topic>clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
            <service>~/get_type_description</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <!-- Plays the plans: references, open-loop commands (the driver's open_loop_owner), patient inputs; may reset the driver and reconfigure the controller. -->
    <enclave path="/sea_bench/sequencer">
      <profiles>
        <profile ns="/" node="sequencer">
          <topics publish="ALLOW">
            <topic>sea/torque_reference</topic>
            <topic>sea/motor/command</topic>
            <topic>sea/external_torque</topic>
            <topic>sea/ground_reaction</topic>
            <topic>sea/experiment/event</topic>
            <topic>rosout</topic>
            <topic>parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>sea/joint_states</topic>
            <topic>diagnostics</topic>
            <topic>sea/plant/description</topic>
            <topic>sea/driver/description</topic>
            <topic>sea/controller/description</topic>
            <topic>clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
            <service>~/get_type_description</service>
          </services>
          <services request="ALLOW">
            <service>sea/driver/reset</service>
            <service>torque_controller/set_parameters</service>
            <service>torque_controller/get_parameters</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <!-- Records every contract topic; writes nothing to the bench. -->
    <enclave path="/sea_bench/bag_recorder">
      <profiles>
        <profile ns="/" node="bag_recorder">
          <topics publish="ALLOW">
            <topic>rosout</topic>
            <topic>parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>sea/raw/sensors</topic>
            <topic>sea/raw/command</topic>
            <topic>sea/motor/command</topic>
            <topic>sea/torque_reference</topic>
            <topic>sea/joint_states</topic>
            <topic>sea/spring/wrench</topic>
            <topic>sea/load_cell/wrench</topic>
            <topic>sea/pressure/a</topic>
            <topic>sea/pressure/b</topic>
            <topic>sea/motor/current</topic>
            <topic>diagnostics</topic>
            <topic>sea/external_torque</topic>
            <topic>sea/ground_reaction</topic>
            <topic>sea/experiment/event</topic>
            <topic>sea/plant/truth</topic>
            <topic>sea/plant/description</topic>
            <topic>sea/driver/description</topic>
            <topic>sea/controller/description</topic>
            <topic>clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
            <service>~/get_type_description</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <!-- A lab operator's tools (monitoring, the reset): reads everything, commands nothing. -->
    <enclave path="/sea_bench/operator">
      <profiles>
        <profile ns="/" node="operator">
          <topics publish="ALLOW">
            <topic>rosout</topic>
            <topic>parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>sea/joint_states</topic>
            <topic>sea/spring/wrench</topic>
            <topic>sea/load_cell/wrench</topic>
            <topic>sea/pressure/a</topic>
            <topic>sea/pressure/b</topic>
            <topic>sea/motor/current</topic>
            <topic>diagnostics</topic>
            <topic>sea/experiment/event</topic>
            <topic>sea/raw/command</topic>
            <topic>sea/motor/command</topic>
            <topic>sea/torque_reference</topic>
            <topic>sea/plant/description</topic>
            <topic>sea/driver/description</topic>
            <topic>sea/controller/description</topic>
            <topic>clock</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
            <service>~/get_type_description</service>
          </services>
          <services request="ALLOW">
            <service>sea/driver/reset</service>
            <service>hw_driver/get_parameters</service>
            <service>hw_driver/list_parameters</service>
            <service>hw_driver/describe_parameters</service>
            <service>torque_controller/get_parameters</service>
            <service>torque_controller/list_parameters</service>
            <service>torque_controller/describe_parameters</service>
          </services>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
