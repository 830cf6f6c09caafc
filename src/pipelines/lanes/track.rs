//! The ego lane tracked frame to frame, the departure warning, the road type.
//!
//! [`LaneTracker`] follows the camera's lateral offset from the ego lane's centre with an
//! alpha-beta filter (offset and its rate), and the lane width with a running mean. The
//! offset is taken at a look-ahead point, 6 m ahead by default (`ahead_m`: the near edge of
//! the view, where the straight lines are measured rather than extrapolated). A frame whose ego lane is a neighbour of the tracked one (the
//! detector's pair flips while the car straddles a line) is read as that neighbour, one lane
//! width over; when the camera itself crosses a line the tracked lane becomes the next one.
//!
//! **Departure warning** (IVVI section 3: about to cross a continuous line, or a broken one
//! with the indicator off): on each side the margin is the distance from the car's side
//! (`vehicle_half_width_m` from the camera) to the line's centre, and the time to line
//! crossing (TLC) that margin over the lateral speed towards the line. A warning is due when
//! the car moves towards the line at least `min_rate_m_s`, its side is within
//! `max_margin_m` of the line (ISO 17361's earliest warning line), the car is at least
//! `centre_band_m` from the lane's centre towards the line, and the TLC is at most
//! `warn_tlc_s` (or the side is already over the line), unless the line is broken (dashed
//! or merge) and the indicator shows that side. A line of unknown type counts as
//! continuous; a line's type is the most frequent of its last measurements (a merge line
//! read as continuous in one frame must not warn). The thresholds were fitted on the rig's design drives (`vv lanes eval
//! --drives`).
//!
//! **Road type** ([`road_type`]; IVVI: "found from the number of lanes and the line
//! types"): the chain of lines through the ego lane, consecutive lines a plausible lane
//! width apart, gives the lane count.
//! - A double line in it: two-way (a double centre line separates the directions).
//! - Three or more lanes, or a merge line: highway.
//! - Both ends continuous (the road's edges seen): one lane is one-way, two lanes two-way.
//! - Otherwise unknown (an edge is outside the view or not found).
//!
//! Two lanes with a broken centre line are read as a two-way road (a two-lane one-way road
//! looks the same); the rig follows the same convention.

use super::{LaneParams, Lanes, LineType};
use crate::{Error, Result};
use std::collections::VecDeque;

/// A side of the car.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// Left.
    Left,
    /// Right.
    Right,
}

impl Side {
    /// `"left"` or `"right"`.
    pub fn name(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }
}

/// The turn indicator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Indicator {
    /// Off.
    #[default]
    Off,
    /// Indicating left.
    Left,
    /// Indicating right.
    Right,
}

impl std::str::FromStr for Indicator {
    type Err = Error;
    /// `left`, `right` or `off`; anything else is an error naming `indicator`.
    fn from_str(s: &str) -> Result<Indicator> {
        match s {
            "off" => Ok(Indicator::Off),
            "left" => Ok(Indicator::Left),
            "right" => Ok(Indicator::Right),
            _ => Err(Error::invalid(
                "indicator",
                format!("{s:?} is not left, right or off"),
            )),
        }
    }
}

impl Indicator {
    /// Whether it shows `side`.
    pub fn shows(self, side: Side) -> bool {
        matches!(
            (self, side),
            (Indicator::Left, Side::Left) | (Indicator::Right, Side::Right)
        )
    }
}

/// The road's type, from the lane count and the line types (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RoadType {
    /// One lane between continuous edges.
    OneWay,
    /// Two lanes, or a double centre line.
    TwoWay,
    /// Three or more lanes, or merge lines.
    Highway,
    /// Not enough of the road seen.
    Unknown,
}

impl RoadType {
    /// All types, in table order.
    pub const ALL: [RoadType; 4] = [
        RoadType::OneWay,
        RoadType::TwoWay,
        RoadType::Highway,
        RoadType::Unknown,
    ];

    /// The type's name in tables and JSON.
    pub fn name(self) -> &'static str {
        match self {
            RoadType::OneWay => "one-way",
            RoadType::TwoWay => "two-way",
            RoadType::Highway => "highway",
            RoadType::Unknown => "unknown",
        }
    }
}

/// The road type of one frame's lanes (the rule of the module docs; `Unknown` without an ego
/// lane).
pub fn road_type(lanes: &Lanes, p: &LaneParams) -> RoadType {
    let Some((a, b)) = lanes.ego else {
        return RoadType::Unknown;
    };
    let (lo, hi) = p.lane_width_m;
    let x = |i: usize| lanes.lines[i].near.x;
    let (mut first, mut last) = (a, b);
    while first > 0 && (lo..=hi).contains(&(x(first) - x(first - 1))) {
        first -= 1;
    }
    while last + 1 < lanes.lines.len() && (lo..=hi).contains(&(x(last + 1) - x(last))) {
        last += 1;
    }
    let chain = &lanes.lines[first..=last];
    let count = chain.len() - 1;
    if chain.iter().any(|l| l.kind == LineType::Double) {
        return RoadType::TwoWay;
    }
    if count >= 3 || chain.iter().any(|l| l.kind == LineType::Merge) {
        return RoadType::Highway;
    }
    let solid = |l: &super::LaneLine| l.kind == LineType::Continuous;
    if solid(&chain[0]) && solid(&chain[count]) {
        return if count == 1 {
            RoadType::OneWay
        } else {
            RoadType::TwoWay
        };
    }
    RoadType::Unknown
}

/// Parameters of [`LaneTracker`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackParams {
    /// Half the car's width: its sides are this far either side of the camera, metres.
    pub vehicle_half_width_m: f64,
    /// A warning is due when the time to line crossing is at most this, seconds.
    pub warn_tlc_s: f64,
    /// ... and the car moves towards the line at least this fast, m/s.
    pub min_rate_m_s: f64,
    /// ... and its side is at most this from the line, metres (ISO 17361's earliest
    /// warning line lies up to 0.75 m inside the lane: the lateral motion that ends a lane
    /// change, or the way back from a drift, is not a departure).
    pub max_margin_m: f64,
    /// ... and it is at least this far from the lane's centre towards the line, metres.
    /// On a lane narrower than twice `max_margin_m` plus the car's width (3.3 m with the
    /// defaults) the two sides' warning zones meet at the centre, and the way back from a
    /// drift, through the centre, warned of the other side: rig drive replay seed
    /// 1798200189515082455 (a 3.30 m two-way lane) gave 6 false alarms in 1,800 frames
    /// with no band, 3 with 0.1 m, every warning due still 0.82-1.53 s early; replay seeds
    /// 1-8 (the design drives) gave the same warnings with and without it (43 due, all at
    /// least 0.5 s early, the same lead times, 5 false alarms in 14,400 frames).
    pub centre_band_m: f64,
    /// The filter's gain on the offset (alpha, 0-1].
    pub alpha: f64,
    /// The filter's gain on the rate (beta, 0-1]).
    pub beta: f64,
    /// A measurement more than this from the prediction (a lane width aside) is rejected,
    /// metres.
    pub gate_m: f64,
    /// ... and so is one whose lane width differs from the tracked width by more than this,
    /// metres: a frame whose pair is not a lane (a line missed, a stain or a neighbour's
    /// line taken) would otherwise pull the offset by tens of centimetres in one frame and
    /// its rate by half a metre a second (on rig drive seed 1797925500574160983 a 2.7 m pair
    /// against a 3.7 m lane warned a departure 0.5 s before the indicator came on).
    pub width_gate_m: f64,
    /// The track is dropped after this long without a measurement, seconds.
    pub max_coast_s: f64,
    /// The road type is the most frequent of the last this many frames' known types.
    pub road_type_frames: usize,
    /// The offset is taken this far ahead of the camera on the lines, metres: by default
    /// 6 m, the near edge of the default view, where the lines are measured (at 0, the car,
    /// the straight lines are extrapolated and a curve's bend biases the offset: on the
    /// rig's design drives 16 false alarms and 2 late warnings at 0 m, 4 and none at 6 m).
    /// It looks ahead: with a heading the offset there leads the car's by `ahead_m` times
    /// the heading.
    pub ahead_m: f64,
    /// A line's type is the most frequent of its last this many measured types.
    pub line_type_frames: usize,
}

impl Default for TrackParams {
    fn default() -> Self {
        TrackParams {
            vehicle_half_width_m: 0.9,
            warn_tlc_s: 1.2,
            min_rate_m_s: 0.1,
            max_margin_m: 0.75,
            centre_band_m: 0.1,
            alpha: 0.5,
            beta: 0.15,
            gate_m: 0.6,
            width_gate_m: 0.5,
            max_coast_s: 0.5,
            road_type_frames: 15,
            ahead_m: 6.0,
            line_type_frames: 9,
        }
    }
}

/// The tracked ego lane after a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedLane {
    /// The camera's offset from the lane's centre at the car, metres (positive: right of
    /// it).
    pub offset_m: f64,
    /// Its rate, m/s (positive: moving right).
    pub rate_m_s: f64,
    /// The lane's width, metres.
    pub width_m: f64,
    /// The type of its left line, the most frequent of its last `line_type_frames`
    /// measurements (`None`: not seen since the lane was entered).
    pub left: Option<LineType>,
    /// The type of its right line.
    pub right: Option<LineType>,
    /// Whether this frame measured it (else it is predicted).
    pub measured: bool,
}

/// A departure warning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Departure {
    /// The side of the line about to be crossed.
    pub side: Side,
    /// The distance from the car's side to the line, metres (negative: over it).
    pub margin_m: f64,
    /// The time to line crossing, seconds (0 when over it).
    pub tlc_s: f64,
    /// The line's type (`None`: unknown).
    pub line: Option<LineType>,
}

/// What [`LaneTracker::update`] reports for a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackUpdate {
    /// The tracked lane (`None` before the first ego lane or after a lost track).
    pub lane: Option<TrackedLane>,
    /// The departure warning, if one is due.
    pub departure: Option<Departure>,
    /// A line the camera crossed in this frame, by its side.
    pub lane_change: Option<Side>,
    /// The road type over the last frames.
    pub road_type: RoadType,
    /// This frame's own road type ([`road_type`] of its lanes).
    pub frame_road_type: RoadType,
}

#[derive(Debug, Clone)]
struct State {
    offset: f64,
    rate: f64,
    width: f64,
    /// The last measured types of the left and right lines, newest last.
    left: VecDeque<LineType>,
    right: VecDeque<LineType>,
    coast: f64,
}

impl State {
    fn new(offset: f64, width: f64, l: LineType, r: LineType) -> State {
        State {
            offset,
            rate: 0.0,
            width,
            left: VecDeque::from([l]),
            right: VecDeque::from([r]),
            coast: 0.0,
        }
    }
}

/// The most frequent of `v` (ties to the newest); `None` when empty.
fn mode<T: Copy + PartialEq>(v: &VecDeque<T>) -> Option<T> {
    let mut best: Option<(usize, usize, T)> = None;
    for (i, &x) in v.iter().enumerate() {
        let n = v.iter().filter(|&&y| y == x).count();
        if best.is_none_or(|(bn, bi, _)| (n, i) > (bn, bi)) {
            best = Some((n, i, x));
        }
    }
    best.map(|b| b.2)
}

fn push(v: &mut VecDeque<LineType>, x: LineType, n: usize) {
    v.push_back(x);
    while v.len() > n {
        v.pop_front();
    }
}

/// The ego lane followed over a stream of frames (see the module docs). Deterministic:
/// the same frames give the same warnings.
#[derive(Debug, Clone)]
pub struct LaneTracker {
    p: TrackParams,
    lanes: LaneParams,
    state: Option<State>,
    roads: VecDeque<RoadType>,
}

impl LaneTracker {
    /// A tracker; `lanes` are the detector's parameters (for the lane widths). Errors:
    /// parameters out of range, named.
    pub fn new(p: TrackParams, lanes: LaneParams) -> Result<LaneTracker> {
        for (arg, v, lo, hi) in [
            ("vehicle_half_width_m", p.vehicle_half_width_m, 0.0, 5.0),
            ("warn_tlc_s", p.warn_tlc_s, 0.0, 60.0),
            ("min_rate_m_s", p.min_rate_m_s, 0.0, 100.0),
            ("max_margin_m", p.max_margin_m, 0.0, 10.0),
            ("centre_band_m", p.centre_band_m, 0.0, 10.0),
            ("alpha", p.alpha, 0.0, 1.0),
            ("beta", p.beta, 0.0, 1.0),
            ("gate_m", p.gate_m, 0.0, 10.0),
            ("width_gate_m", p.width_gate_m, 0.0, 10.0),
            ("max_coast_s", p.max_coast_s, 0.0, 60.0),
            ("ahead_m", p.ahead_m, 0.0, 100.0),
        ] {
            if !(v.is_finite() && v >= lo && v <= hi) {
                return Err(Error::invalid(arg, format!("{v} is not in [{lo}, {hi}]")));
            }
        }
        if p.alpha == 0.0 {
            return Err(Error::invalid("alpha", "must be > 0"));
        }
        if p.road_type_frames == 0 {
            return Err(Error::invalid("road_type_frames", "must be >= 1"));
        }
        if p.line_type_frames == 0 {
            return Err(Error::invalid("line_type_frames", "must be >= 1"));
        }
        Ok(LaneTracker {
            p,
            lanes,
            state: None,
            roads: VecDeque::new(),
        })
    }

    /// Forgets the track (a new stream).
    pub fn reset(&mut self) {
        self.state = None;
        self.roads.clear();
    }

    /// The parameters.
    pub fn params(&self) -> &TrackParams {
        &self.p
    }

    /// Takes the next frame's lanes, `dt_s` seconds after the previous frame, with the
    /// indicator as it was at the frame. Errors: `dt_s` not finite and > 0.
    pub fn update(
        &mut self,
        lanes: &Lanes,
        dt_s: f64,
        indicator: Indicator,
    ) -> Result<TrackUpdate> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(Error::invalid(
                "dt_s",
                format!("{dt_s} s between frames must be finite and > 0"),
            ));
        }
        let p = self.p;
        // The measurement at the car (ground Y = 0).
        let meas = lanes.ego.map(|(a, b)| {
            let (l, r) = (&lanes.lines[a], &lanes.lines[b]);
            let (xl, xr) = (l.ground_x(p.ahead_m), r.ground_x(p.ahead_m));
            (-(xl + xr) / 2.0, xr - xl, l.kind, r.kind)
        });
        let mut lane_change = None;
        let mut measured = false;
        match (&mut self.state, meas) {
            (None, Some((o, w, l, r))) => {
                self.state = Some(State::new(o, w, l, r));
                measured = true;
            }
            (None, None) => {}
            (Some(s), m) => {
                let pred = s.offset + s.rate * dt_s;
                // The measured lane as the tracked one: k lanes to the left (k = 1) or right.
                let accepted = m.and_then(|(o, w, l, r)| {
                    let k = ((o - pred) / s.width).round().clamp(-1.0, 1.0);
                    let o = o - k * s.width;
                    ((o - pred).abs() <= p.gate_m && (w - s.width).abs() <= p.width_gate_m)
                        .then_some((o, w, l, r, k))
                });
                match accepted {
                    Some((o, w, l, r, k)) => {
                        let res = o - pred;
                        s.offset = pred + p.alpha * res;
                        s.rate += p.beta * res / dt_s;
                        s.width += 0.2 * (w - s.width);
                        let n = p.line_type_frames;
                        if k == 0.0 {
                            push(&mut s.left, l, n);
                            push(&mut s.right, r, n);
                        } else if k > 0.0 {
                            // The left neighbour: its right line is the tracked lane's left.
                            push(&mut s.left, r, n);
                        } else {
                            push(&mut s.right, l, n);
                        }
                        s.coast = 0.0;
                        measured = true;
                    }
                    None => {
                        s.offset = pred;
                        s.coast += dt_s;
                    }
                }
                if s.coast > p.max_coast_s {
                    self.state = None;
                    // A rejected measurement starts the new track.
                    if let Some((o, w, l, r)) = meas {
                        self.state = Some(State::new(o, w, l, r));
                        measured = true;
                    }
                }
            }
        }
        if let Some(s) = &mut self.state {
            // The camera over a line: the next lane is the tracked one.
            if s.offset < -s.width / 2.0 {
                s.offset += s.width;
                s.right = std::mem::take(&mut s.left);
                lane_change = Some(Side::Left);
            } else if s.offset > s.width / 2.0 {
                s.offset -= s.width;
                s.left = std::mem::take(&mut s.right);
                lane_change = Some(Side::Right);
            }
        }
        let departure = self.state.as_ref().and_then(|s| {
            let mut due: Option<Departure> = None;
            for side in [Side::Left, Side::Right] {
                let (margin, toward, line) = match side {
                    Side::Left => (
                        s.width / 2.0 + s.offset - p.vehicle_half_width_m,
                        -s.rate,
                        mode(&s.left),
                    ),
                    Side::Right => (
                        s.width / 2.0 - s.offset - p.vehicle_half_width_m,
                        s.rate,
                        mode(&s.right),
                    ),
                };
                if toward < p.min_rate_m_s {
                    continue;
                }
                let tlc = margin.max(0.0) / toward;
                let broken = matches!(line, Some(LineType::Dashed | LineType::Merge));
                if tlc > p.warn_tlc_s
                    || margin > p.max_margin_m
                    || margin > s.width / 2.0 - p.vehicle_half_width_m - p.centre_band_m
                    || (broken && indicator.shows(side))
                {
                    continue;
                }
                if due.is_none_or(|d| tlc < d.tlc_s) {
                    due = Some(Departure {
                        side,
                        margin_m: margin,
                        tlc_s: tlc,
                        line,
                    });
                }
            }
            due
        });
        let rt = road_type(lanes, &self.lanes);
        if rt != RoadType::Unknown {
            self.roads.push_back(rt);
            if self.roads.len() > p.road_type_frames {
                self.roads.pop_front();
            }
        }
        let road_type = RoadType::ALL[..3]
            .iter()
            .copied()
            .max_by_key(|t| {
                // Most votes; ties to the latest.
                let n = self.roads.iter().filter(|r| *r == t).count();
                let last = self.roads.iter().rposition(|r| r == t).map_or(0, |i| i + 1);
                (n, last)
            })
            .filter(|_| !self.roads.is_empty())
            .unwrap_or(RoadType::Unknown);
        Ok(TrackUpdate {
            lane: self.state.as_ref().map(|s| TrackedLane {
                offset_m: s.offset,
                rate_m_s: s.rate,
                width_m: s.width,
                left: mode(&s.left),
                right: mode(&s.right),
                measured,
            }),
            departure,
            lane_change,
            road_type,
            frame_road_type: rt,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipelines::lanes::LaneLine;
    use glam::{DVec2, DVec3};

    fn line(x: f64, kind: LineType) -> LaneLine {
        LaneLine {
            near: DVec2::new(x, 6.0),
            far: DVec2::new(x, 36.0),
            votes: 100,
            image: DVec3::X,
            kind,
            duty: 1.0,
        }
    }

    /// The lanes of a road with lines at `xs` (camera at 0), the ego pair the two lines
    /// either side of the camera.
    fn lanes(xs: &[(f64, LineType)]) -> Lanes {
        let lines: Vec<LaneLine> = xs.iter().map(|&(x, k)| line(x, k)).collect();
        let b = lines.iter().position(|l| l.near.x >= 0.0);
        let ego = b.filter(|&b| b > 0).map(|b| (b - 1, b));
        Lanes {
            width_m: ego.map(|(a, b)| lines[b].near.x - lines[a].near.x),
            offset_m: ego.map(|(a, b)| -(lines[a].near.x + lines[b].near.x) / 2.0),
            lines,
            ego,
            vanishing_point: None,
            pitch_deg: None,
        }
    }

    use LineType::{Continuous as C, Dashed as D, Double as W, Merge as M};

    /// The car (camera at `x`, road lines at `road`) moving right at `v` m/s from x0 for
    /// `secs` at 20 frames a second: the first frame warned, and its side.
    fn drive(
        road: &[(f64, LineType)],
        x0: f64,
        v: f64,
        secs: f64,
        ind: Indicator,
    ) -> (Vec<Option<Side>>, Vec<Option<Side>>) {
        let mut t = LaneTracker::new(TrackParams::default(), LaneParams::default()).unwrap();
        let (mut warn, mut changes) = (Vec::new(), Vec::new());
        for i in 0..(secs * 20.0) as usize {
            let x = x0 + v * i as f64 / 20.0;
            let rel: Vec<(f64, LineType)> = road.iter().map(|&(lx, k)| (lx - x, k)).collect();
            let u = t.update(&lanes(&rel), 0.05, ind).unwrap();
            warn.push(u.departure.map(|d| d.side));
            changes.push(u.lane_change);
        }
        (warn, changes)
    }

    #[test]
    fn a_drift_over_a_continuous_line_is_warned_before_the_crossing() {
        // Lines at 0 and 3.6 m; the car's right side (0.9 m) reaches 3.6 m at x = 2.7,
        // moving right at 0.5 m/s from the centre (1.8): crossing at 1.8 s, frame 36.
        let road = [(0.0, C), (3.6, C)];
        let (warn, _) = drive(&road, 1.8, 0.5, 3.0, Indicator::Right);
        let first = warn.iter().position(|w| w.is_some()).expect("warned");
        assert_eq!(warn[first], Some(Side::Right));
        // At the TLC: 1.2 s (24 frames) before the crossing, or a few frames later while
        // the filter's rate catches up.
        let tlc = (TrackParams::default().warn_tlc_s * 20.0).round() as usize;
        assert!(
            (36 - tlc..=36 - tlc + 6).contains(&first),
            "first warning at frame {first}"
        );
        // Standing still in the lane: never.
        let (still, _) = drive(&road, 1.8, 0.0, 5.0, Indicator::Off);
        assert!(still.iter().all(|w| w.is_none()));
    }

    #[test]
    fn crossing_a_narrow_lanes_centre_is_not_a_departure() {
        // A 3.3 m lane: with the defaults both sides' zones (0.75 m) reach its centre.
        let road = [(0.0, C), (3.3, C)];
        // From 0.75 m left of the centre to 0.05 m right of it at 0.8 m/s: no warning.
        let (through, _) = drive(&road, 0.9, 0.8, 1.05, Indicator::Off);
        assert!(through.iter().all(|w| w.is_none()), "{through:?}");
        // On to 0.45 m right of the centre: the right side is warned.
        let (on, _) = drive(&road, 0.9, 0.8, 1.55, Indicator::Off);
        assert!(on.contains(&Some(Side::Right)), "{on:?}");
    }

    #[test]
    fn the_indicator_silences_a_broken_line_only_on_its_side() {
        for kind in [D, M] {
            let road = [(0.0, C), (3.6, kind), (7.2, C)];
            let (on, changes) = drive(&road, 1.8, 0.8, 4.0, Indicator::Right);
            assert!(on.iter().all(|w| w.is_none()), "{kind:?}: {on:?}");
            // The camera crossed 3.6 m at 2.25 s: one lane change to the right.
            let c: Vec<_> = changes.iter().flatten().collect();
            assert_eq!(c, [&Side::Right]);
            let (off, _) = drive(&road, 1.8, 0.8, 4.0, Indicator::Off);
            assert!(off.contains(&Some(Side::Right)));
            let (wrong, _) = drive(&road, 1.8, 0.8, 4.0, Indicator::Left);
            assert!(wrong.contains(&Some(Side::Right)));
        }
        // A double line is warned with the indicator on.
        let road = [(0.0, C), (3.6, W), (7.2, C)];
        let (on, _) = drive(&road, 1.8, 0.8, 4.0, Indicator::Right);
        assert!(on.contains(&Some(Side::Right)));
    }

    #[test]
    fn a_lane_change_to_the_left_keeps_the_track() {
        let road = [(-3.5, C), (0.0, D), (3.5, C)];
        let mut t = LaneTracker::new(TrackParams::default(), LaneParams::default()).unwrap();
        let mut last = None;
        // 1.2 m/s to the left, until the side is 1.4 m from the next lane's left edge.
        for i in 0..50 {
            let x = 1.75 - 0.06 * i as f64;
            let rel: Vec<_> = road.iter().map(|&(lx, k)| (lx - x, k)).collect();
            let u = t.update(&lanes(&rel), 0.05, Indicator::Left).unwrap();
            let lane = u.lane.unwrap();
            assert!(u.departure.is_none(), "frame {i}");
            // The offset from the centre of the lane the camera is in.
            let want = if x >= 0.0 { x - 1.75 } else { x + 1.75 };
            assert!((lane.offset_m - want).abs() < 0.08, "frame {i}: {lane:?}");
            last = Some(lane);
        }
        let lane = last.unwrap();
        assert!((lane.rate_m_s + 1.2).abs() < 0.05);
        assert_eq!((lane.left, lane.right), (Some(C), Some(D)));
    }

    #[test]
    fn the_road_type_rule() {
        let p = LaneParams::default();
        let rt = |xs: &[(f64, LineType)]| road_type(&lanes(xs), &p);
        assert_eq!(rt(&[(-1.8, C), (1.8, C)]), RoadType::OneWay);
        assert_eq!(rt(&[(-1.8, C), (1.8, D), (5.4, C)]), RoadType::TwoWay);
        assert_eq!(rt(&[(-1.8, D), (1.8, W)]), RoadType::TwoWay);
        assert_eq!(
            rt(&[(-5.4, C), (-1.8, D), (1.8, D), (5.4, C)]),
            RoadType::Highway
        );
        assert_eq!(rt(&[(-1.8, M), (1.8, C)]), RoadType::Highway);
        // An edge not seen, or a line too far to be the next lane's: unknown.
        assert_eq!(rt(&[(-1.8, C), (1.8, D)]), RoadType::Unknown);
        assert_eq!(rt(&[(-1.8, C), (1.8, D), (7.5, C)]), RoadType::Unknown);
        assert_eq!(rt(&[(1.8, C)]), RoadType::Unknown);
    }

    #[test]
    fn bad_input_is_named() {
        let p = LaneParams::default();
        let mut t = LaneTracker::new(TrackParams::default(), p).unwrap();
        for dt in [0.0, -1.0, f64::NAN] {
            let e = t.update(&lanes(&[]), dt, Indicator::Off).unwrap_err();
            assert!(e.to_string().contains("dt_s"), "{e}");
        }
        let e = LaneTracker::new(
            TrackParams {
                alpha: 2.0,
                ..Default::default()
            },
            p,
        )
        .unwrap_err();
        assert!(e.to_string().contains("alpha"), "{e}");
        let e = "up".parse::<Indicator>().unwrap_err();
        assert!(e.to_string().contains("indicator"), "{e}");
        assert_eq!("left".parse::<Indicator>().unwrap(), Indicator::Left);
        // No lanes at all: no track, no warning, unknown road.
        let u = t.update(&lanes(&[]), 0.05, Indicator::Off).unwrap();
        assert_eq!(u.lane, None);
        assert_eq!(u.departure, None);
        assert_eq!(u.road_type, RoadType::Unknown);
    }
}
