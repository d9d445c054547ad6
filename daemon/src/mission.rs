//! Missions as the daemon keeps them: the exact waypoints sent to the robot, with the id and
//! CRC the robot reports back, and the few a session keeps at hand.

use std::collections::VecDeque;
use std::sync::Arc;

use waylink_firmware::Point;
use waylink_protocol::mission_crc;

use crate::ids::{Hex, MissionId};

/// A mission the daemon uploaded.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StoredMission {
    /// Mission id.
    pub mission_id: MissionId,
    /// CRC-32 of the waypoints as sent.
    pub crc: Hex,
    /// The waypoints, mm, exactly as sent (rounded to the wire's `f32`).
    pub waypoints: Vec<Point>,
    /// True if the daemon prepended the robot's position as waypoint 0 (an upload
    /// `?from=robot` from afar): the uploader's own waypoints begin at waypoint 1. Missions
    /// stored before this was kept read as false.
    #[serde(default)]
    pub start_added: bool,
}

impl StoredMission {
    /// The mission `mission_id` of `points`, rounded to what the wire carries, with its CRC
    /// (the points as given: no start added).
    pub fn new(mission_id: MissionId, points: &[Point]) -> Self {
        let wire = wire_points(points);
        Self {
            mission_id,
            crc: Hex(mission_crc(&wire)),
            waypoints: wire
                .iter()
                .map(|p| Point {
                    x: f64::from(p.x),
                    y: f64::from(p.y),
                })
                .collect(),
            start_added: false,
        }
    }

    /// The waypoints as the wire carries them.
    pub fn wire(&self) -> Vec<waylink_protocol::Point> {
        wire_points(&self.waypoints)
    }
}

fn wire_points(points: &[Point]) -> Vec<waylink_protocol::Point> {
    points
        .iter()
        .map(|p| waylink_protocol::Point {
            x: p.x as f32,
            y: p.y as f32,
        })
        .collect()
}

/// Missions a session keeps at hand: the latest few it uploaded or looked up, newest last.
#[derive(Debug, Default)]
pub struct KnownMissions {
    missions: VecDeque<Arc<StoredMission>>,
}

impl KnownMissions {
    /// Missions kept; older ones are looked up in the store again when needed.
    pub const CAPACITY: usize = 4;

    /// Keeps `mission`, forgetting the oldest one beyond [`Self::CAPACITY`].
    pub fn insert(&mut self, mission: Arc<StoredMission>) {
        self.missions.retain(|m| m.mission_id != mission.mission_id);
        if self.missions.len() == Self::CAPACITY {
            self.missions.pop_front();
        }
        self.missions.push_back(mission);
    }

    /// The mission `id`, if kept.
    pub fn get(&self, id: MissionId) -> Option<&Arc<StoredMission>> {
        self.missions.iter().find(|m| m.mission_id == id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mission_holds_what_the_wire_carries() {
        let mission = StoredMission::new(
            MissionId::new(1),
            &[Point { x: 0.1, y: 0.0 }, Point { x: 100.0, y: 0.0 }],
        );
        assert_eq!(mission.waypoints[0].x, f64::from(0.1f32));
        assert_eq!(mission.crc.0, mission_crc(&mission.wire()));
    }

    #[test]
    fn known_missions_keep_the_newest() {
        let mut known = KnownMissions::default();
        for id in 1..=5 {
            known.insert(Arc::new(StoredMission::new(MissionId::new(id), &[])));
        }
        assert!(known.get(MissionId::new(1)).is_none());
        assert!((2..=5).all(|id| known.get(MissionId::new(id)).is_some()));
    }
}
