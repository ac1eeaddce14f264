//! Pictures of episodes in the style of the paper's Fig. 4, as self-contained SVG.
//!
//! One picture per episode: the landmarks (spread; with the 0.1 occupancy radius dashed) or
//! the obstacles and the prey's path (tag), each robot's path over the 25 steps with a hollow
//! start and a filled end marker drawn at the robot's true size, and the contacts that count
//! against or for the team: in spread a red cross at the midpoint of every pair of robots closer
//! than 0.3 (a collision, SPEC §2), in tag a red cross where a predator touches the prey
//! (within 0.125, SPEC §3). Hand-written SVG; any browser shows it.

use std::path::{Path, PathBuf};

use crate::firmware::EpisodeTrace;
use crate::svg::{escape, points, Document};
use crate::world::{Scenario, Vec2, N_AGENTS};

/// Width and height of the picture in pixels.
const CANVAS: f64 = 640.0;
/// Pixels kept free around the world's bounding box.
const MARGIN: f64 = 40.0;
/// One colour per robot.
const ROBOT_COLOURS: [&str; N_AGENTS] = ["#1f77b4", "#ff7f0e", "#9467bd"];
/// Spread: centre distance below which two robots collide (sizes 0.15 + 0.15).
const SPREAD_COLLISION: f64 = 0.30;
/// Spread: robot radius.
const SPREAD_ROBOT_SIZE: f64 = 0.15;
/// Spread: landmark radius and the occupancy radius of the benchmark.
const LANDMARK_SIZE: f64 = 0.05;
const OCCUPIED_RADIUS: f64 = 0.1;
/// Tag: predator and prey radii, obstacle radius, touching distance.
const PREDATOR_SIZE: f64 = 0.075;
const PREY_SIZE: f64 = 0.05;
const OBSTACLE_SIZE: f64 = 0.2;
const TOUCH: f64 = 0.125;

/// World → pixel mapping that keeps the aspect ratio and puts +y up.
struct Frame {
    min: Vec2,
    scale: f64,
}

impl Frame {
    fn fit(points: impl Iterator<Item = Vec2>, pad: f64) -> Frame {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in points {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if !(lo[0].is_finite() && lo[1].is_finite() && hi[0].is_finite() && hi[1].is_finite()) {
            (lo, hi) = ([-1.0; 2], [1.0; 2]);
        }
        let span = (hi[0] - lo[0]).max(hi[1] - lo[1]) + 2.0 * pad;
        let scale = (CANVAS - 2.0 * MARGIN) / span.max(1e-9);
        let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
        Frame {
            min: [centre[0] - span / 2.0, centre[1] - span / 2.0],
            scale,
        }
    }

    fn x(&self, p: Vec2) -> f64 {
        MARGIN + (p[0] - self.min[0]) * self.scale
    }

    fn y(&self, p: Vec2) -> f64 {
        CANVAS - MARGIN - (p[1] - self.min[1]) * self.scale
    }

    fn len(&self, world: f64) -> f64 {
        world * self.scale
    }
}

fn distance(a: Vec2, b: Vec2) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// A red cross of half-size `r` pixels at world point `p`.
fn cross(svg: &mut Document, f: &Frame, p: Vec2, r: f64, title: &str) {
    let (x, y) = (f.x(p), f.y(p));
    svg.line(format_args!(
        r#"<g class="contact"><title>{}</title><line x1="{:.2}" y1="{:.2}" x2="{:.2}" y2="{:.2}" stroke="red" stroke-width="2"/><line x1="{:.2}" y1="{:.2}" x2="{:.2}" y2="{:.2}" stroke="red" stroke-width="2"/></g>"#,
        escape(title),
        x - r,
        y - r,
        x + r,
        y + r,
        x - r,
        y + r,
        x + r,
        y - r
    ));
}

fn polyline(svg: &mut Document, f: &Frame, path: &[Vec2], class: &str, colour: &str, dash: &str) {
    svg.line(format_args!(
        r#"<polyline class="{class}" points="{}" fill="none" stroke="{colour}" stroke-width="2"{dash}/>"#,
        points(path.iter().map(|&p| (f.x(p), f.y(p))))
    ));
}

/// The two caption lines of an episode picture: what it shows, and how it went.
pub fn caption(trace: &EpisodeTrace, seed: u64, episode: u64) -> [String; 2] {
    let o = &trace.outcome;
    let yes_no = |b: bool| if b { "yes" } else { "no" };
    let result = match trace.scenario {
        Scenario::SimpleSpread => format!(
            "{} (covered: {}, collision: {})",
            if o.success() { "success" } else { "failure" },
            yes_no(o.covered),
            yes_no(o.collision)
        ),
        Scenario::SimpleTagCoop => {
            if o.caught {
                "prey caught".to_owned()
            } else {
                "prey not caught".to_owned()
            }
        }
    };
    [
        format!("{} · seed {seed} · episode {episode}", trace.scenario),
        format!("return {:.2} · {result}", o.ret),
    ]
}

/// The SVG document of one episode.
pub fn episode_svg(trace: &EpisodeTrace, seed: u64, episode: u64) -> String {
    let spread = trace.scenario == Scenario::SimpleSpread;
    let frame = Frame::fit(
        trace
            .positions
            .iter()
            .flatten()
            .chain(&trace.landmarks)
            .copied(),
        if spread {
            SPREAD_ROBOT_SIZE
        } else {
            OBSTACLE_SIZE
        },
    );
    let mut svg = Document::new(CANVAS, CANVAS, "", true);
    svg.line(format_args!(
        r#"<rect width="{CANVAS}" height="{CANVAS}" fill="white"/>"#
    ));
    for (line, text) in caption(trace, seed, episode).iter().enumerate() {
        svg.line(format_args!(
            r#"<text x="10" y="{}" font-family="sans-serif" font-size="13">{}</text>"#,
            18 + 16 * line,
            escape(text)
        ));
    }
    // Legend: one swatch per robot (and the prey), bottom left.
    let mut legend: Vec<(String, &str)> = (0..N_AGENTS)
        .map(|k| (format!("robot {k}"), ROBOT_COLOURS[k]))
        .collect();
    if !spread {
        legend.push(("prey".to_owned(), "#2ca02c"));
    }
    for (k, (name, colour)) in legend.iter().enumerate() {
        let x = 10.0 + 80.0 * k as f64;
        svg.line(format_args!(
            r#"<line x1="{x}" y1="{y}" x2="{}" y2="{y}" stroke="{colour}" stroke-width="3"/><text x="{}" y="{}" font-family="sans-serif" font-size="12">{name}</text>"#,
            x + 18.0,
            x + 22.0,
            CANVAS - 10.0 + 4.0,
            y = CANVAS - 10.0
        ));
    }

    // Static entities first, so paths are drawn over them.
    for (l, &p) in trace.landmarks.iter().enumerate() {
        let (x, y) = (frame.x(p), frame.y(p));
        if spread {
            svg.line(format_args!(
                r##"<circle class="landmark" cx="{x:.2}" cy="{y:.2}" r="{:.2}" fill="#444"><title>landmark {l}</title></circle>"##,
                frame.len(LANDMARK_SIZE)
            ));
            svg.line(format_args!(
                r##"<circle cx="{x:.2}" cy="{y:.2}" r="{:.2}" fill="none" stroke="#444" stroke-dasharray="3,3"/>"##,
                frame.len(OCCUPIED_RADIUS)
            ));
        } else {
            svg.line(format_args!(
                r##"<circle class="obstacle" cx="{x:.2}" cy="{y:.2}" r="{:.2}" fill="#bbb" stroke="#666"><title>obstacle {l}</title></circle>"##,
                frame.len(OBSTACLE_SIZE)
            ));
        }
    }

    let world_agents = trace.positions.first().map_or(0, Vec::len);
    let path_of = |k: usize| -> Vec<Vec2> { trace.positions.iter().map(|row| row[k]).collect() };
    for k in 0..world_agents {
        let path = path_of(k);
        let is_prey = !spread && k == N_AGENTS;
        let (class, colour, size, dash) = if is_prey {
            (
                "prey-path",
                "#2ca02c",
                PREY_SIZE,
                r#" stroke-dasharray="6,3""#,
            )
        } else if spread {
            (
                "robot-path",
                ROBOT_COLOURS[k % N_AGENTS],
                SPREAD_ROBOT_SIZE,
                "",
            )
        } else {
            ("robot-path", ROBOT_COLOURS[k % N_AGENTS], PREDATOR_SIZE, "")
        };
        polyline(&mut svg, &frame, &path, class, colour, dash);
        let name = if is_prey {
            "prey".to_owned()
        } else {
            format!("robot {k}")
        };
        if let (Some(&start), Some(&end)) = (path.first(), path.last()) {
            svg.line(format_args!(
                r#"<circle class="start" cx="{:.2}" cy="{:.2}" r="{:.2}" fill="none" stroke="{colour}" stroke-width="1.5"><title>{name} start</title></circle>"#,
                frame.x(start),
                frame.y(start),
                frame.len(size)
            ));
            svg.line(format_args!(
                r#"<circle class="end" cx="{:.2}" cy="{:.2}" r="{:.2}" fill="{colour}" fill-opacity="0.5" stroke="{colour}"><title>{name} end</title></circle>"#,
                frame.x(end),
                frame.y(end),
                frame.len(size)
            ));
        }
    }

    // Contacts, on the post-step states only (the reset state is never judged, SPEC §2).
    for (t, row) in trace.positions.iter().enumerate().skip(1) {
        if spread {
            for i in 0..row.len() {
                for j in i + 1..row.len() {
                    if distance(row[i], row[j]) < SPREAD_COLLISION {
                        let mid = [(row[i][0] + row[j][0]) / 2.0, (row[i][1] + row[j][1]) / 2.0];
                        cross(
                            &mut svg,
                            &frame,
                            mid,
                            5.0,
                            &format!("collision robots {i} and {j}, step {t}"),
                        );
                    }
                }
            }
        } else if row.len() > N_AGENTS {
            for i in 0..N_AGENTS {
                if distance(row[i], row[N_AGENTS]) < TOUCH {
                    cross(
                        &mut svg,
                        &frame,
                        row[N_AGENTS],
                        5.0,
                        &format!("robot {i} touches the prey, step {t}"),
                    );
                }
            }
        }
    }
    svg.finish()
}

/// File name of an episode picture.
pub fn episode_file_name(scenario: Scenario, seed: u64, episode: u64) -> String {
    format!("{}_seed{seed}_episode{episode:04}.svg", scenario.name())
}

/// Writes the picture of one episode into `dir` (atomically) and returns its path.
pub fn write_episode_svg(
    dir: &Path,
    trace: &EpisodeTrace,
    seed: u64,
    episode: u64,
) -> std::io::Result<PathBuf> {
    let path = dir.join(episode_file_name(trace.scenario, seed, episode));
    crate::atomic_file::write_atomic(&path, episode_svg(trace, seed, episode).as_bytes())?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::firmware::Swarm;
    use crate::testkit::{random_team, team_blobs};
    use crate::world::{Env, EnvConfig};

    fn check_well_formed(doc: &str) -> Vec<String> {
        crate::svg::element_names(doc).unwrap_or_else(|e| panic!("{e}:\n{doc}"))
    }

    fn trace(scenario: Scenario, episode: u64) -> EpisodeTrace {
        let team = random_team(scenario, 2);
        let mut swarm = Swarm::boot(&team_blobs(&team, 1), scenario, None).unwrap();
        swarm.trace_episode(&mut Env::new(EnvConfig::new(scenario)), 5, episode)
    }

    #[test]
    fn pictures_are_well_formed_with_one_path_per_moving_agent() {
        for (scenario, robots, prey, statics) in [
            (Scenario::SimpleSpread, 3, 0, "landmark"),
            (Scenario::SimpleTagCoop, 3, 1, "obstacle"),
        ] {
            let t = trace(scenario, 0);
            assert_eq!(t.positions.len(), 26);
            let svg = episode_svg(&t, 5, 0);
            let names = check_well_formed(&svg);
            assert_eq!(names[0], "svg");
            assert_eq!(
                names.iter().filter(|n| *n == "polyline").count(),
                robots + prey
            );
            assert_eq!(svg.matches(r#"class="robot-path""#).count(), robots);
            assert_eq!(svg.matches(r#"class="prey-path""#).count(), prey);
            assert_eq!(svg.matches(r#"class="start""#).count(), robots + prey);
            assert_eq!(svg.matches(r#"class="end""#).count(), robots + prey);
            assert_eq!(
                svg.matches(&format!(r#"class="{statics}""#)).count(),
                scenario.n_landmarks()
            );
            // Every polyline visits all 26 states.
            for line in svg.lines().filter(|l| l.starts_with("<polyline")) {
                let points = line.split("points=\"").nth(1).unwrap();
                let points = points.split('"').next().unwrap();
                assert_eq!(points.split(' ').count(), 26);
            }
        }
    }

    #[test]
    fn collisions_are_marked_where_robots_are_closer_than_the_collision_distance() {
        let mut t = trace(Scenario::SimpleSpread, 1);
        // Put robots 0 and 1 on top of each other at step 3 and robot 2 far away throughout:
        // the picture then has at least that one collision cross; and count exactly.
        t.positions[3][1] = [t.positions[3][0][0] + 0.1, t.positions[3][0][1]];
        let expected: usize = t
            .positions
            .iter()
            .skip(1)
            .map(|row| {
                let mut n = 0;
                for i in 0..3 {
                    for j in i + 1..3 {
                        n += usize::from(distance(row[i], row[j]) < 0.3);
                    }
                }
                n
            })
            .sum();
        assert!(expected >= 1);
        let svg = episode_svg(&t, 5, 1);
        check_well_formed(&svg);
        assert_eq!(svg.matches(r#"class="contact""#).count(), expected);
        assert!(svg.contains("collision robots 0 and 1, step 3"));
    }

    #[test]
    fn written_files_are_named_by_scenario_seed_and_episode() {
        let dir = std::env::temp_dir().join(format!("render_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let t = trace(Scenario::SimpleTagCoop, 2);
        let path = write_episode_svg(&dir, &t, 5, 2).unwrap();
        assert!(path.ends_with("simple_tag_coop_seed5_episode0002.svg"));
        check_well_formed(&std::fs::read_to_string(&path).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
