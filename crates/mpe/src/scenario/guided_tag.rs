//! The paper's guided tag scenarios (mpe-legacy.md §5): `simple_tag_guided` (1v1),
//! `simple_tag_guided_1v2` and `simple_tag_guided_2v1`.
//!
//! They are simple_tag without obstacles, with distance shaping and a larger catch reward,
//! and they end agents that leave the arena ([`Scenario::default_arena_exit`]). Only their
//! `make` lives here: it resolves the variant into team sizes and the catch reward and
//! yields `Kind::Tag { catch, shaping: true, .. }`, so reset, observation and rewards are
//! simple_tag's (one copy of that code, no drift between the two).
//!
//! [`Scenario::default_arena_exit`]: super::Scenario::default_arena_exit

use super::{Built, GuidedVariant, Kind, simple_tag};
use crate::world::{AgentBody, LandmarkBody};

/// The bodies of `variant` (simple_tag's, no obstacles) with shaping on.
pub(super) fn make(legacy_names: bool, variant: GuidedVariant) -> (Vec<AgentBody>, Vec<LandmarkBody>, Built) {
    let (adv, good, catch) = match variant {
        GuidedVariant::OneVsOne => (1, 1, 500.0),
        GuidedVariant::OneVsTwo => (2, 1, 100.0),
        GuidedVariant::TwoVsOne => (1, 2, 100.0),
    };
    let (agents, landmarks) = simple_tag::bodies(legacy_names, adv, good, 0);
    (
        agents,
        landmarks,
        Built {
            kind: Kind::Tag { catch, shaping: true, terminate: false, curriculum: false, nb: Default::default() },
            num_adv: adv,
            dim_c: 2,
        },
    )
}
