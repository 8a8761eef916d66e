//! UR's RTDE field names and their exact types, for outputs and inputs.
//!
//! Clients such as ur_rtde decode samples with their own per-name types, not with the types
//! a controller answers, so a controller (or our emulator) must answer exactly UR's type for
//! each name. The names and types are those of UR's RTDE guide as restated in the protocol
//! reference (`shared/docs/rtde-protocol.md`, sections 3 and 5) and cross-checked against the
//! type table of UR's C++ client library. Register fields are families with an index range.

use crate::codec::DataType;

use DataType::{Bool, Double, Int32, Uint8, Uint32, Uint64, Vector3d, Vector6Int32, Vector6d};

/// Output fields with a fixed name.
const OUTPUTS: &[(&str, DataType)] = &[
    ("timestamp", Double),
    ("target_q", Vector6d),
    ("target_qd", Vector6d),
    ("target_qdd", Vector6d),
    ("target_current", Vector6d),
    ("target_moment", Vector6d),
    ("actual_q", Vector6d),
    ("actual_qd", Vector6d),
    ("actual_current", Vector6d),
    ("actual_current_window", Vector6d),
    ("joint_control_output", Vector6d),
    ("actual_TCP_pose", Vector6d),
    ("actual_TCP_speed", Vector6d),
    ("actual_TCP_force", Vector6d),
    ("target_TCP_pose", Vector6d),
    ("target_TCP_speed", Vector6d),
    ("actual_digital_input_bits", Uint64),
    ("joint_temperatures", Vector6d),
    ("actual_execution_time", Double),
    ("robot_mode", Int32),
    ("joint_mode", Vector6Int32),
    ("safety_mode", Int32),
    ("safety_status", Int32),
    ("actual_tool_accelerometer", Vector3d),
    ("speed_scaling", Double),
    ("target_speed_fraction", Double),
    ("actual_momentum", Double),
    ("actual_main_voltage", Double),
    ("actual_robot_voltage", Double),
    ("actual_robot_current", Double),
    ("actual_joint_voltage", Vector6d),
    ("actual_digital_output_bits", Uint64),
    ("runtime_state", Uint32),
    ("elbow_position", Vector3d),
    ("elbow_velocity", Vector3d),
    ("robot_status_bits", Uint32),
    ("safety_status_bits", Uint32),
    ("analog_io_types", Uint32),
    ("standard_analog_input0", Double),
    ("standard_analog_input1", Double),
    ("standard_analog_output0", Double),
    ("standard_analog_output1", Double),
    ("io_current", Double),
    ("euromap67_input_bits", Uint32),
    ("euromap67_output_bits", Uint32),
    ("euromap67_24V_voltage", Double),
    ("euromap67_24V_current", Double),
    ("tool_mode", Uint32),
    ("tool_analog_input_types", Uint32),
    ("tool_analog_input0", Double),
    ("tool_analog_input1", Double),
    ("tool_output_voltage", Int32),
    ("tool_output_current", Double),
    ("tool_temperature", Double),
    ("tcp_force_scalar", Double),
    ("output_bit_registers0_to_31", Uint32),
    ("output_bit_registers32_to_63", Uint32),
    ("input_bit_registers0_to_31", Uint32),
    ("input_bit_registers32_to_63", Uint32),
    ("payload", Double),
    ("payload_cog", Vector3d),
    ("payload_inertia", Vector6d),
    ("script_control_line", Uint32),
    ("ft_raw_wrench", Vector6d),
    ("joint_position_deviation_ratio", Double),
    ("collision_detection_ratio", Double),
    ("time_scale_source", Int32),
    ("tcp_offset", Vector6d),
];

/// Input fields with a fixed name (writable through input recipes).
const INPUTS: &[(&str, DataType)] = &[
    ("speed_slider_mask", Uint32),
    ("speed_slider_fraction", Double),
    ("standard_digital_output_mask", Uint8),
    ("standard_digital_output", Uint8),
    ("configurable_digital_output_mask", Uint8),
    ("configurable_digital_output", Uint8),
    ("tool_digital_output_mask", Uint8),
    ("tool_digital_output", Uint8),
    ("standard_analog_output_mask", Uint8),
    ("standard_analog_output_type", Uint8),
    ("standard_analog_output_0", Double),
    ("standard_analog_output_1", Double),
    ("input_bit_registers0_to_31", Uint32),
    ("input_bit_registers32_to_63", Uint32),
    ("external_force_torque", Vector6d),
];

/// Register families: `(prefix, first index, last index, type)`.
const OUTPUT_REGISTERS: &[(&str, u32, u32, DataType)] = &[
    ("output_int_register_", 0, 47, Int32),
    ("output_double_register_", 0, 47, Double),
    ("output_bit_register_", 64, 127, Bool),
    // Inputs can be read back as outputs.
    ("input_int_register_", 0, 47, Int32),
    ("input_double_register_", 0, 47, Double),
    ("input_bit_register_", 64, 127, Bool),
];

const INPUT_REGISTERS: &[(&str, u32, u32, DataType)] = &[
    ("input_int_register_", 0, 47, Int32),
    ("input_double_register_", 0, 47, Double),
    ("input_bit_register_", 64, 127, Bool),
];

fn register(name: &str, families: &[(&str, u32, u32, DataType)]) -> Option<DataType> {
    for &(prefix, lo, hi, t) in families {
        if let Some(digits) = name.strip_prefix(prefix) {
            // Refuse "+1", "01" and the like: the controller knows only the plain spelling.
            if digits.is_empty() || (digits.len() > 1 && digits.starts_with('0')) {
                return None;
            }
            if !digits.bytes().all(|b| b.is_ascii_digit()) {
                return None;
            }
            let n: u32 = digits.parse().ok()?;
            return (lo..=hi).contains(&n).then_some(t);
        }
    }
    None
}

/// UR's type of an output field, `None` when the controller would answer `NOT_FOUND`.
pub fn output_type(name: &str) -> Option<DataType> {
    OUTPUTS.iter().find(|(n, _)| *n == name).map(|&(_, t)| t).or_else(|| register(name, OUTPUT_REGISTERS))
}

/// UR's type of an input field, `None` when the controller would answer `NOT_FOUND`.
pub fn input_type(name: &str) -> Option<DataType> {
    INPUTS.iter().find(|(n, _)| *n == name).map(|&(_, t)| t).or_else(|| register(name, INPUT_REGISTERS))
}

/// Every output name of the table, registers included (for tests of the emulator).
#[doc(hidden)]
pub mod tests_support {
    /// All output names.
    pub fn all_output_names() -> Vec<String> {
        let mut v: Vec<String> = super::OUTPUTS.iter().map(|(n, _)| (*n).to_owned()).collect();
        for &(prefix, lo, hi, _) in super::OUTPUT_REGISTERS {
            v.extend((lo..=hi).map(|i| format!("{prefix}{i}")));
        }
        v
    }
}

/// Enumerations of the state fields (protocol reference, section 5.2).
pub mod modes {
    /// `robot_mode` RUNNING.
    pub const ROBOT_RUNNING: i32 = 7;
    /// `robot_mode` IDLE (powered, brakes engaged).
    pub const ROBOT_IDLE: i32 = 5;
    /// `robot_mode` POWER_OFF.
    pub const ROBOT_POWER_OFF: i32 = 3;
    /// `safety_mode` NORMAL.
    pub const SAFETY_NORMAL: i32 = 1;
    /// `safety_mode` PROTECTIVE_STOP.
    pub const SAFETY_PROTECTIVE_STOP: i32 = 3;
    /// `runtime_state` STOPPED.
    pub const RUNTIME_STOPPED: u32 = 1;
    /// `runtime_state` PLAYING.
    pub const RUNTIME_PLAYING: u32 = 2;
    /// `runtime_state` PAUSED.
    pub const RUNTIME_PAUSED: u32 = 4;
    /// `robot_status_bits` bit 0: power on.
    pub const STATUS_POWER_ON: u32 = 1 << 0;
    /// `robot_status_bits` bit 1: a program is running.
    pub const STATUS_PROGRAM_RUNNING: u32 = 1 << 1;
    /// `safety_status_bits` bit 0: normal.
    pub const SAFETY_BIT_NORMAL: u32 = 1 << 0;
    /// `safety_status_bits` bit 2: protective stopped.
    pub const SAFETY_BIT_PROTECTIVE_STOP: u32 = 1 << 2;

    /// The dashboard name of a `robot_mode` value.
    pub fn robot_mode_name(mode: i32) -> &'static str {
        match mode {
            -1 => "NO_CONTROLLER",
            0 => "DISCONNECTED",
            1 => "CONFIRM_SAFETY",
            2 => "BOOTING",
            3 => "POWER_OFF",
            4 => "POWER_ON",
            5 => "IDLE",
            6 => "BACKDRIVE",
            7 => "RUNNING",
            8 => "UPDATING_FIRMWARE",
            _ => "UNKNOWN",
        }
    }

    /// The dashboard name of a `safety_mode` value.
    pub fn safety_mode_name(mode: i32) -> &'static str {
        match mode {
            1 => "NORMAL",
            2 => "REDUCED",
            3 => "PROTECTIVE_STOP",
            4 => "RECOVERY",
            5 => "SAFEGUARD_STOP",
            6 => "SYSTEM_EMERGENCY_STOP",
            7 => "ROBOT_EMERGENCY_STOP",
            8 => "VIOLATION",
            9 => "FAULT",
            10 => "VALIDATE_JOINT_ID",
            11 => "UNDEFINED",
            12 => "AUTOMATIC_MODE_SAFEGUARD_STOP",
            13 => "SYSTEM_THREE_POSITION_ENABLING_STOP",
            _ => "UNKNOWN",
        }
    }

    /// The `robot_mode` value of a dashboard name.
    pub fn robot_mode_from_name(name: &str) -> Option<i32> {
        (-1..=8).find(|&m| robot_mode_name(m) == name)
    }

    /// The `safety_mode` value of a dashboard name.
    pub fn safety_mode_from_name(name: &str) -> Option<i32> {
        (1..=13).find(|&m| safety_mode_name(m) == name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn types_of_the_fields_clients_decode_themselves() {
        // The examples the protocol reference singles out (section 3), and the control recipe.
        for (name, t) in [
            ("runtime_state", Uint32),
            ("robot_mode", Int32),
            ("joint_mode", Vector6Int32),
            ("actual_digital_output_bits", Uint64),
            ("safety_status_bits", Uint32),
            ("output_int_register_0", Int32),
            ("output_double_register_47", Double),
            ("output_bit_register_64", Bool),
            ("input_int_register_24", Int32),
            ("actual_tool_accelerometer", Vector3d),
        ] {
            assert_eq!(output_type(name), Some(t), "{name}");
        }
        for (name, t) in [
            ("input_int_register_0", Int32),
            ("input_double_register_17", Double),
            ("external_force_torque", Vector6d),
            ("standard_digital_output_mask", Uint8),
            ("speed_slider_mask", Uint32),
        ] {
            assert_eq!(input_type(name), Some(t), "{name}");
        }
    }

    #[test]
    fn unknown_names_and_indices_are_not_found() {
        for name in [
            "",
            "actual_q ",
            "output_int_register_48",
            "output_int_register_",
            "output_int_register_01",
            "output_int_register_+1",
            "output_bit_register_63",
            "no_such_field",
        ] {
            assert_eq!(output_type(name), None, "{name:?}");
        }
        // Outputs are not inputs.
        assert_eq!(input_type("actual_q"), None);
        assert_eq!(input_type("output_int_register_0"), None);
    }

    #[test]
    fn ur_rtde_default_receive_list_is_known() {
        // rtde-handshake.md section 5: the 58 fields ur_rtde asks for at 5.11.
        let mut list: Vec<String> = "timestamp,target_q,target_qd,target_qdd,target_current,target_moment,\
            actual_q,actual_qd,actual_current,joint_control_output,actual_TCP_pose,actual_TCP_speed,\
            actual_TCP_force,target_TCP_pose,target_TCP_speed,actual_digital_input_bits,joint_temperatures,\
            actual_execution_time,robot_mode,joint_mode,safety_mode,actual_tool_accelerometer,speed_scaling,\
            target_speed_fraction,actual_momentum,actual_main_voltage,actual_robot_voltage,actual_robot_current,\
            actual_joint_voltage,actual_digital_output_bits,runtime_state,standard_analog_input0,\
            standard_analog_input1,standard_analog_output0,standard_analog_output1,robot_status_bits,\
            safety_status_bits,ft_raw_wrench,payload,payload_cog,payload_inertia,output_int_register_2"
            .split(',')
            .map(str::to_owned)
            .collect();
        for i in 12..=19 {
            list.push(format!("output_int_register_{i}"));
        }
        for i in 12..=19 {
            list.push(format!("output_double_register_{i}"));
        }
        assert_eq!(list.len(), 58);
        for name in &list {
            assert!(output_type(name).is_some(), "{name}");
        }
    }

    #[test]
    fn mode_names_round_trip() {
        for m in -1..=8 {
            assert_eq!(modes::robot_mode_from_name(modes::robot_mode_name(m)), Some(m));
        }
        for m in 1..=13 {
            assert_eq!(modes::safety_mode_from_name(modes::safety_mode_name(m)), Some(m));
        }
    }
}
