//! The dynamic part of a spec: the movers and how every method is driven among them.

use qpath_algorithms::Avoidance;
use qpath_environments::{Cell, Mdp, Motion, Mover};

use super::SpecError;
use super::file::{DynamicFile, MoverFile};

/// A planner baseline among movers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DrivePlanner {
    /// D* Lite replanning around sensed movers, with the spec's avoidance.
    DStarLite,
    /// The static A* path, driven blind.
    AStar,
    /// The static A* path, waiting whenever the next cell is taken.
    AStarWait,
}

impl DrivePlanner {
    /// Every planner baseline.
    pub const ALL: [DrivePlanner; 3] = [
        DrivePlanner::DStarLite,
        DrivePlanner::AStar,
        DrivePlanner::AStarWait,
    ];

    /// Its name in specs and tables.
    pub fn name(self) -> &'static str {
        match self {
            DrivePlanner::DStarLite => "dstar-lite",
            DrivePlanner::AStar => "astar",
            DrivePlanner::AStarWait => "astar-wait",
        }
    }
}

/// The validated `[dynamic]` part.
#[derive(Debug, Clone)]
pub struct DynamicConfig {
    /// The movers, checked against the map.
    pub movers: Vec<Mover>,
    /// Avoidance for learned policies and D* Lite.
    pub avoidance: Avoidance,
    /// Steps per drive.
    pub budget: usize,
    /// D* Lite's sensing radius.
    pub sense_radius: usize,
    /// Planner baselines.
    pub planners: Vec<DrivePlanner>,
}

/// Checks `[[environment.movers]]` and `[dynamic]` together: both or neither.
pub(super) fn validate_dynamic(
    movers_file: &[MoverFile],
    dynamic: Option<&DynamicFile>,
    step_cap: usize,
    mdp: &Mdp,
    field: &impl Fn(&str, String) -> SpecError,
) -> Result<Option<DynamicConfig>, SpecError> {
    let Some(dynamic) = dynamic else {
        if movers_file.is_empty() {
            return Ok(None);
        }
        return Err(field(
            "dynamic",
            "a spec with environment.movers needs a [dynamic] table (at least `budget`)"
                .to_string(),
        ));
    };
    if movers_file.is_empty() {
        return Err(field(
            "dynamic",
            "needs at least one [[environment.movers]]".to_string(),
        ));
    }
    let mut movers = Vec::new();
    for (index, spec) in movers_file.iter().enumerate() {
        let name = format!("environment.movers[{index}]");
        let cell = |[x, y]: [usize; 2]| Cell::new(x, y);
        let motion = match (&spec.route, spec.random_walk) {
            (Some(route), None) => Motion::Patrol(route.iter().copied().map(cell).collect()),
            (None, Some(start)) => Motion::RandomWalk(cell(start)),
            _ => {
                return Err(field(
                    &name,
                    format!(
                        "mover {:?}: give exactly one of `route` and `random_walk`",
                        spec.name
                    ),
                ));
            }
        };
        if movers.iter().any(|m: &Mover| m.name() == spec.name) {
            return Err(field(
                &name,
                format!("duplicate mover name {:?}", spec.name),
            ));
        }
        movers.push(
            Mover::new(&spec.name, motion, spec.speed, mdp.grid())
                .map_err(|e| field(&name, e.to_string()))?,
        );
    }
    let avoidance = Avoidance::from_name(&dynamic.avoidance).ok_or_else(|| {
        field(
            "dynamic.avoidance",
            format!(
                "must be \"blind\", \"wait\" or \"next-best\", found {:?}",
                dynamic.avoidance
            ),
        )
    })?;
    if dynamic.budget == 0 || dynamic.budget > 1_000_000 {
        return Err(field(
            "dynamic.budget",
            format!("must be in 1..=1000000, found {}", dynamic.budget),
        ));
    }
    // Traffic holds every mover's cell at every step of a drive (and of an online episode).
    let horizon = dynamic.budget.max(step_cap);
    if horizon.saturating_mul(movers.len()) > 50_000_000 {
        return Err(field(
            "environment.movers",
            format!(
                "{} movers over {horizon} steps is more traffic than supported (50 million mover-steps)",
                movers.len()
            ),
        ));
    }
    let planners = match &dynamic.planners {
        None => DrivePlanner::ALL.to_vec(),
        Some(names) => names
            .iter()
            .map(|name| {
                super::by_name(&DrivePlanner::ALL, DrivePlanner::name, name, "planner")
                    .map_err(|m| field("dynamic.planners", m))
            })
            .collect::<Result<_, _>>()?,
    };
    Ok(Some(DynamicConfig {
        movers,
        avoidance,
        budget: dynamic.budget,
        sense_radius: dynamic.sense_radius,
        planners,
    }))
}
