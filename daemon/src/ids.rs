//! Identifiers: mission ids, run ids and the one hex form every 32-bit id, CRC and boot id
//! takes in the API, and [`IdSource`], through which a session draws new ids (injected, so
//! the session core holds no randomness of its own and tests can fix the ids).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A 32-bit value shown as 8 lowercase hex digits (`00c0ffee`): CRCs, boot ids, mission ids.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Hex(pub u32);

impl fmt::Display for Hex {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:08x}", self.0)
    }
}

impl Serialize for Hex {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Hex {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = <std::borrow::Cow<'de, str>>::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// Why a hex id did not parse.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{0}` is not 1 to 8 hex digits")]
pub struct BadHex(pub String);

impl FromStr for Hex {
    type Err = BadHex;

    fn from_str(text: &str) -> Result<Self, BadHex> {
        if text.is_empty() || text.len() > 8 {
            return Err(BadHex(text.to_string()));
        }
        u32::from_str_radix(text, 16)
            .map(Self)
            .map_err(|_| BadHex(text.to_string()))
    }
}

/// The id of a mission. The daemon never gives a mission id 0: the robot reports 0 for "no
/// mission".
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct MissionId(pub Hex);

impl MissionId {
    /// The id as the wire carries it.
    pub fn new(raw: u32) -> Self {
        Self(Hex(raw))
    }

    /// The raw value.
    pub fn get(self) -> u32 {
        self.0.0
    }
}

impl fmt::Display for MissionId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

impl FromStr for MissionId {
    type Err = BadHex;

    fn from_str(text: &str) -> Result<Self, BadHex> {
        text.parse().map(Self)
    }
}

/// The id of a run: its start in Unix ms (13 hex digits, so ids sort by time) and a 16-bit
/// tag that tells apart runs started in the same millisecond.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(transparent)]
pub struct RunId(String);

impl RunId {
    /// The id of a run started at `started_at_ms` (Unix ms) with `tag`.
    pub fn new(started_at_ms: u64, tag: u16) -> Self {
        Self(format!("{started_at_ms:013x}{tag:04x}"))
    }

    /// The id as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for RunId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// Where a session's new ids come from.
pub trait IdSource: Send {
    /// A candidate mission id (the caller skips 0 and ids it already holds).
    fn mission_id(&mut self) -> u32;
    /// A tag for a run id.
    fn run_tag(&mut self) -> u16;
    /// The first command id (command ids count up from it).
    fn first_command_id(&mut self) -> u16;
}

/// Ids from a random generator seeded by the operating system: what a daemon uses, so ids of
/// one run of the daemon differ from those of the last.
pub struct RandomIds(rand_chacha::ChaCha8Rng);

impl RandomIds {
    /// A generator seeded from the operating system.
    pub fn from_os() -> Self {
        use rand::SeedableRng;
        Self(rand_chacha::ChaCha8Rng::from_os_rng())
    }

    /// A generator with a fixed seed, for reproducible ids.
    pub fn seeded(seed: u64) -> Self {
        use rand::SeedableRng;
        Self(rand_chacha::ChaCha8Rng::seed_from_u64(seed))
    }
}

impl IdSource for RandomIds {
    fn mission_id(&mut self) -> u32 {
        rand::Rng::random(&mut self.0)
    }

    fn run_tag(&mut self) -> u16 {
        rand::Rng::random(&mut self.0)
    }

    fn first_command_id(&mut self) -> u16 {
        rand::Rng::random(&mut self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_read_and_print_as_8_hex_digits() {
        let id = MissionId::new(0xc0ffee);
        assert_eq!(id.to_string(), "00c0ffee");
        assert_eq!(serde_json::to_string(&id).unwrap(), "\"00c0ffee\"");
        assert_eq!("00c0ffee".parse::<MissionId>().unwrap(), id);
        assert_eq!(
            serde_json::from_str::<MissionId>("\"00c0ffee\"").unwrap(),
            id
        );
        for bad in ["", "123456789", "xyz", "-1"] {
            assert_eq!(bad.parse::<Hex>(), Err(BadHex(bad.to_string())), "{bad}");
        }
    }

    #[test]
    fn run_ids_sort_by_start_time() {
        let a = RunId::new(1_700_000_000_000, 0xffff);
        let b = RunId::new(1_700_000_000_001, 0);
        assert_eq!(a.as_str(), "0018bcfe56800ffff");
        assert!(a < b);
    }

    #[test]
    fn seeded_ids_repeat() {
        let mut a = RandomIds::seeded(7);
        let mut b = RandomIds::seeded(7);
        assert_eq!(
            (a.mission_id(), a.run_tag(), a.first_command_id()),
            (b.mission_id(), b.run_tag(), b.first_command_id())
        );
    }
}
