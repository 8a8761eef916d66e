//! The RTDE side of the world: input ownership per connection, input fields written into the
//! registers, and every output field with UR's type.

use super::World;
use robot_ur5e::codec::{DataType, Value};
use robot_ur5e::fields::{self, modes};

impl World {
    /// Claims input fields for a connection; returns, per field, whether another owns it.
    pub fn claim_inputs(&mut self, conn: u64, names: &[String]) -> Vec<bool> {
        let in_use: Vec<bool> =
            names.iter().map(|n| self.owners.get(n).is_some_and(|&o| o != conn)).collect();
        if !in_use.iter().any(|&b| b) {
            for n in names {
                self.owners.insert(n.clone(), conn);
            }
        }
        in_use
    }

    /// Releases every field a connection owns (on disconnect).
    pub fn release_inputs(&mut self, conn: u64) {
        self.owners.retain(|_, &mut o| o != conn);
    }

    /// The owner of an input field.
    pub fn owner(&self, name: &str) -> Option<u64> {
        self.owners.get(name).copied()
    }

    fn register_index(name: &str, prefix: &str) -> Option<usize> {
        name.strip_prefix(prefix)?.parse().ok()
    }

    /// Writes one input field (from an input data package).
    pub fn write_input(&mut self, name: &str, v: Value) {
        self.last_update.insert(name.to_owned(), self.time_s);
        match (name, v) {
            (_, Value::Int32(x)) if name.starts_with("input_int_register_") => {
                if let Some(i) = Self::register_index(name, "input_int_register_").filter(|&i| i < 48) {
                    self.record_int_input(i, self.in_int[i], x);
                    self.in_int[i] = x;
                }
            }
            (_, Value::Double(x)) if name.starts_with("input_double_register_") => {
                if let Some(i) = Self::register_index(name, "input_double_register_").filter(|&i| i < 48) {
                    if x.to_bits() != self.in_double[i].to_bits() {
                        self.record_double_input(i);
                    }
                    self.in_double[i] = x;
                }
            }
            (_, Value::Bool(b)) if name.starts_with("input_bit_register_") => {
                if let Some(i) = Self::register_index(name, "input_bit_register_").filter(|&i| i < 128) {
                    self.in_bits = (self.in_bits & !(1u128 << i)) | (u128::from(b) << i);
                }
            }
            ("input_bit_registers0_to_31", Value::Uint32(x)) => {
                self.in_bits = (self.in_bits & !0xffff_ffff) | u128::from(x);
            }
            ("input_bit_registers32_to_63", Value::Uint32(x)) => {
                self.in_bits = (self.in_bits & !(0xffff_ffffu128 << 32)) | (u128::from(x) << 32);
            }
            ("speed_slider_fraction", Value::Double(x)) => self.speed_slider = x.clamp(0.0, 1.0),
            _ => {}
        }
    }

    /// Reads an input integer register (for tests and the emulated programs).
    pub fn input_int(&self, i: usize) -> i32 {
        self.in_int.get(i).copied().unwrap_or(0)
    }

    /// Reads an input double register.
    pub fn input_double(&self, i: usize) -> f64 {
        self.in_double.get(i).copied().unwrap_or(0.0)
    }

    /// Reads an output integer register.
    pub fn output_int(&self, i: usize) -> i32 {
        self.out_int.get(i).copied().unwrap_or(0)
    }

    pub(super) fn set_out_int(&mut self, i: usize, v: i32) {
        if let Some(r) = self.out_int.get_mut(i) {
            *r = v;
        }
    }

    /// The value of an output field, with UR's type; `None` for names that are not outputs.
    pub fn output_value(&mut self, name: &str) -> Option<Value> {
        let t = fields::output_type(name)?;
        let v = match name {
            "timestamp" => Value::Double(self.faults.frozen.map_or(self.time_s, |f| f.0)),
            "actual_TCP_pose" if self.faults.frozen.is_some() => {
                Value::Vector6d(self.faults.frozen.map_or([0.0; 6], |f| f.1))
            }
            "actual_q" | "target_q" => Value::Vector6d(self.q),
            "actual_qd" | "target_qd" => Value::Vector6d(self.qd),
            "actual_TCP_pose" => {
                let mut p = self.tcp.to_pose();
                for (x, d) in p.iter_mut().zip(self.faults.pose_offset_m) {
                    *x += d;
                }
                if self.faults.pose_noise_m > 0.0 {
                    for x in p.iter_mut().take(3) {
                        *x += self.faults.pose_noise_m * self.gauss();
                    }
                }
                Value::Vector6d(p)
            }
            "target_TCP_pose" => Value::Vector6d(self.target.to_pose()),
            "actual_TCP_speed" | "target_TCP_speed" => Value::Vector6d(self.twist),
            "robot_mode" => Value::Int32(self.robot_mode),
            "safety_mode" | "safety_status" => Value::Int32(self.safety_mode),
            "runtime_state" => Value::Uint32(self.runtime_state()),
            "robot_status_bits" => Value::Uint32(self.robot_status_bits()),
            "safety_status_bits" => Value::Uint32(self.safety_status_bits()),
            "speed_scaling" => {
                Value::Double(if self.safety_mode == modes::SAFETY_NORMAL { 1.0 } else { 0.0 })
            }
            "target_speed_fraction" => Value::Double(self.speed_slider),
            // 253 = JOINT_RUNNING_MODE, 236 = JOINT_POWER_OFF_MODE.
            "joint_mode" => {
                Value::Vector6Int32([if self.robot_mode == modes::ROBOT_RUNNING { 253 } else { 236 }; 6])
            }
            "joint_temperatures" => Value::Vector6d([31.5; 6]),
            "actual_main_voltage" | "actual_robot_voltage" => Value::Double(48.0),
            "actual_joint_voltage" => Value::Vector6d([48.0; 6]),
            "actual_execution_time" => Value::Double(0.3),
            "actual_tool_accelerometer" => Value::Vector3d([0.0, 0.0, 9.81]),
            "output_bit_registers0_to_31" => Value::Uint32(self.out_bits as u32),
            "output_bit_registers32_to_63" => Value::Uint32((self.out_bits >> 32) as u32),
            "input_bit_registers0_to_31" => Value::Uint32(self.in_bits as u32),
            "input_bit_registers32_to_63" => Value::Uint32((self.in_bits >> 32) as u32),
            _ => {
                let reg = |p: &str| Self::register_index(name, p);
                if let Some(i) = reg("output_int_register_") {
                    Value::Int32(self.output_int(i))
                } else if let Some(i) = reg("output_double_register_") {
                    Value::Double(self.out_double.get(i).copied().unwrap_or(0.0))
                } else if let Some(i) = reg("output_bit_register_") {
                    Value::Bool(self.out_bits >> i.min(127) & 1 == 1)
                } else if let Some(i) = reg("input_int_register_") {
                    Value::Int32(self.input_int(i))
                } else if let Some(i) = reg("input_double_register_") {
                    Value::Double(self.input_double(i))
                } else if let Some(i) = reg("input_bit_register_") {
                    Value::Bool(self.in_bits >> i.min(127) & 1 == 1)
                } else {
                    Value::zero(t).unwrap_or(Value::Double(0.0))
                }
            }
        };
        debug_assert_eq!(v.data_type(), t, "{name}");
        Some(if v.data_type() == t { v } else { Value::zero(t).unwrap_or(v) })
    }

    /// UR's type of an output field (for setup replies).
    pub fn output_type(name: &str) -> Option<DataType> {
        fields::output_type(name)
    }
}
