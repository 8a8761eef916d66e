//! RTDE watchdogs: installed on an input field (`rtde_set_watchdog`, or by our control
//! script), checked every control cycle.

use super::{Watchdog, WatchdogAction, World};

impl World {
    /// Installs a watchdog on an input field, as `rtde_set_watchdog` does.
    pub fn set_watchdog(&mut self, field: &str, min_frequency_hz: f64, action: WatchdogAction) {
        self.watchdogs.retain(|w| w.field != field);
        if min_frequency_hz > 0.0 {
            self.last_update.insert(field.to_owned(), self.time_s);
            self.watchdogs.push(Watchdog { field: field.to_owned(), min_frequency_hz, action });
        }
    }

    pub(super) fn check_watchdogs(&mut self) {
        let now = self.time_s;
        let mut fired = None;
        for w in &self.watchdogs {
            let last = self.last_update.get(&w.field).copied().unwrap_or(now);
            if now - last > 1.0 / w.min_frequency_hz {
                fired = Some(w.clone());
                break;
            }
        }
        if let Some(w) = fired {
            let msg =
                format!("RTDE watchdog: {} not updated for {:.0} ms", w.field, 1000.0 / w.min_frequency_hz);
            match w.action {
                WatchdogAction::Ignore => {
                    self.log.push((2, msg));
                    self.last_update.insert(w.field, now);
                }
                WatchdogAction::Pause | WatchdogAction::Stop => {
                    self.log.push((1, msg));
                    self.end_program("watchdog");
                }
            }
        }
    }
}
