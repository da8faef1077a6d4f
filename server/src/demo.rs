//! The demo challenge of `serve --demo` (SPEC 4): three tracks (LiDAR, visual, fusion) with
//! thirteen synthetic sequences in the paper's categories, three participant teams and two
//! organisers' baselines of clearly different quality (one incomplete), generated
//! deterministically here and submitted through the same validation, queue and evaluator as
//! any upload. Each category is harder for some sensors than for others, as in the paper:
//! geometric degeneracy (corridors, caves) for LiDAR methods, visual degradation (darkness,
//! smoke) for camera methods; mixed sequences are harder for all, simulation easier. Each track
//! also gets a sample submission that scores. Seeded once per data directory.

use std::fmt::Write;

use slamboard_evaluator::formats::Format;

use crate::auth::{self, TeamMember};
use crate::db::submissions::Metadata;
use crate::db::{settings, teams, tracks, users};
use crate::error::{ApiError, ApiResult};
use crate::state::AppState;
use crate::store::Store;
use crate::submissions::Role;
use crate::tracks::{NewSequence, TrackSettings, add_ground_truth, create_track};
use crate::upload::{self, IncomingFile};

const SEEDED_KEY: &str = "demo_seeded";
/// The demo organiser's username.
pub const ORGANISER: &str = "organiser";

/// SplitMix64: a tiny deterministic generator, so the demo is the same on every machine.
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal (Box-Muller).
    fn normal(&mut self) -> f64 {
        let u = self.unit().max(1e-300);
        let v = self.unit();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

struct Pose {
    t: f64,
    p: [f64; 3],
    /// yaw, pitch, roll (radians)
    ypr: [f64; 3],
}

fn quaternion(ypr: [f64; 3]) -> [f64; 4] {
    let (cy, sy) = ((ypr[0] / 2.0).cos(), (ypr[0] / 2.0).sin());
    let (cp, sp) = ((ypr[1] / 2.0).cos(), (ypr[1] / 2.0).sin());
    let (cr, sr) = ((ypr[2] / 2.0).cos(), (ypr[2] / 2.0).sin());
    // x, y, z, w of R = Rz(yaw) Ry(pitch) Rx(roll)
    [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]
}

fn tum(poses: &[Pose]) -> String {
    let mut out = String::from("# timestamp tx ty tz qx qy qz qw\n");
    for p in poses {
        let q = quaternion(p.ypr);
        let _ = writeln!(
            out,
            "{:.6} {:.6} {:.6} {:.6} {:.9} {:.9} {:.9} {:.9}",
            p.t, p.p[0], p.p[1], p.p[2], q[0], q[1], q[2], q[3]
        );
    }
    out
}

/// A smooth ground-truth path: 90 s at 20 Hz, shaped by the sequence's seed.
fn ground_truth(seed: u64) -> Vec<Pose> {
    let mut rng = Rng(seed);
    let (a, b, c) = (
        5.0 + 20.0 * rng.unit(),
        5.0 + 15.0 * rng.unit(),
        0.5 + 2.0 * rng.unit(),
    );
    let (w1, w2, w3) = (
        0.05 + 0.1 * rng.unit(),
        0.05 + 0.1 * rng.unit(),
        0.1 + 0.3 * rng.unit(),
    );
    let phase = 6.0 * rng.unit();
    let t0 = 1_690_000_000.0 + 1000.0 * (seed % 97) as f64;
    (0..1800)
        .map(|i| {
            let s = i as f64 * 0.05;
            let p = [
                a * (w1 * s + phase).sin(),
                b * (w2 * s).sin(),
                c * (w3 * s).sin(),
            ];
            let (dx, dy) = (a * w1 * (w1 * s + phase).cos(), b * w2 * (w2 * s).cos());
            Pose {
                t: t0 + s,
                p,
                ypr: [dy.atan2(dx), 0.05 * (0.7 * s).sin(), 0.08 * (0.5 * s).cos()],
            }
        })
        .collect()
}

/// A baseline's quality: position noise (m), drift (m/s), rotation noise (rad), and the
/// fraction of the sequence it covers.
#[derive(Clone, Copy)]
struct Quality {
    noise: f64,
    drift: f64,
    rot_noise: f64,
    coverage: f64,
}

/// An estimate of `gt`: every other pose (10 Hz), seen in another frame, with drift and noise.
fn estimate(gt: &[Pose], q: Quality, seed: u64) -> Vec<Pose> {
    let mut rng = Rng(seed);
    let theta = 2.0 * rng.unit();
    let (ct, st) = (theta.cos(), theta.sin());
    let shift = [10.0 * rng.unit(), -5.0 * rng.unit(), rng.unit()];
    let n = ((gt.len() as f64) * q.coverage) as usize;
    let mut walk = [0.0f64; 3];
    gt[..n]
        .iter()
        .step_by(2)
        .map(|g| {
            let dt = g.t - gt[0].t;
            for w in &mut walk {
                *w += q.noise * 0.05 * rng.normal();
            }
            let x = [
                g.p[0] + q.drift * dt + q.noise * rng.normal() + walk[0],
                g.p[1] + q.noise * rng.normal() + walk[1],
                g.p[2] - 0.5 * q.drift * dt + q.noise * rng.normal() + walk[2],
            ];
            let p = [
                ct * x[0] - st * x[1] + shift[0],
                st * x[0] + ct * x[1] + shift[1],
                x[2] + shift[2],
            ];
            let ypr = [
                g.ypr[0] + theta + q.rot_noise * rng.normal(),
                g.ypr[1] + q.rot_noise * rng.normal(),
                g.ypr[2] + q.rot_noise * rng.normal(),
            ];
            Pose {
                t: g.t + 0.002,
                p,
                ypr,
            }
        })
        .collect()
}

struct DemoTrack {
    slug: &'static str,
    name: &'static str,
    modality: &'static str,
    description: &'static str,
    sequences: &'static [(&'static str, &'static str, &'static str)],
}

const TRACKS: [DemoTrack; 3] = [
    DemoTrack {
        slug: "lidar",
        name: "LiDAR-inertial",
        modality: "lidar",
        description: "LiDAR and IMU: tunnels, caves and open spaces.",
        sequences: &[
            ("long-corridor", "Long corridor", "geometric"),
            ("cave-01", "Cave 01", "geometric"),
            ("multi-floor", "Multi-floor", "mixed"),
            ("urban-night", "Urban at night", "mixed"),
            ("sim-tunnel", "Simulated tunnel", "simulation"),
        ],
    },
    DemoTrack {
        slug: "visual",
        name: "Visual-inertial",
        modality: "visual",
        description: "Cameras and IMU: darkness, smoke and texture-poor walls.",
        sequences: &[
            ("dark-room", "Dark room", "visual"),
            ("smoke", "Smoke", "visual"),
            ("lab-loop", "Lab loop", "mixed"),
            ("sim-office", "Simulated office", "simulation"),
        ],
    },
    DemoTrack {
        slug: "fusion",
        name: "Multi-modal fusion",
        modality: "fusion",
        description: "Any combination of LiDAR, cameras, thermal and IMU.",
        sequences: &[
            ("mine", "Mine", "geometric"),
            ("night-forest", "Night forest", "visual"),
            ("stairs", "Stairs", "mixed"),
            ("sim-cave", "Simulated cave", "simulation"),
        ],
    },
];

/// How much harder (noise and drift multiplied) a sequence of `category` is for a method with
/// `sensors`.
fn difficulty(category: &str, sensors: &str) -> f64 {
    let lidar = sensors.contains("LiDAR");
    let camera = sensors.contains("camera");
    match category {
        "geometric" if lidar && !camera => 3.0,
        "geometric" => 1.5,
        "visual" if camera && !lidar => 4.0,
        "visual" => 1.3,
        "mixed" => 2.0,
        "simulation" => 0.6,
        _ => 1.0,
    }
}

impl Quality {
    fn harder(self, factor: f64) -> Self {
        Self {
            noise: self.noise * factor,
            drift: self.drift * factor,
            rot_noise: self.rot_noise * factor,
            coverage: self.coverage,
        }
    }
}

/// The quality of the tracks' sample submissions: a middling method.
const SAMPLE: Quality = Quality {
    noise: 0.05,
    drift: 0.004,
    rot_noise: 0.015,
    coverage: 1.0,
};

/// The demo's teams: name, method, sensors, quality, and whether the organisers submit it as a
/// baseline (the others are participants' entries).
const TEAMS: [(&str, &str, &str, Quality, bool); 5] = [
    (
        "Team Tartan",
        "SuperOdom",
        "LiDAR + IMU + camera",
        Quality {
            noise: 0.01,
            drift: 0.0005,
            rot_noise: 0.003,
            coverage: 1.0,
        },
        false,
    ),
    (
        "Team Kestrel",
        "KestrelLIO",
        "LiDAR + IMU",
        Quality {
            noise: 0.03,
            drift: 0.002,
            rot_noise: 0.01,
            coverage: 1.0,
        },
        false,
    ),
    (
        "Team Lumen",
        "LumenVIO",
        "stereo camera + IMU",
        Quality {
            noise: 0.08,
            drift: 0.01,
            rot_noise: 0.02,
            coverage: 1.0,
        },
        false,
    ),
    (
        "Team Drift",
        "DriftyOdom",
        "monocular camera + IMU",
        Quality {
            noise: 0.2,
            drift: 0.03,
            rot_noise: 0.06,
            coverage: 1.0,
        },
        true,
    ),
    (
        "Team Partial",
        "HalfSLAM",
        "LiDAR",
        Quality {
            noise: 0.04,
            drift: 0.003,
            rot_noise: 0.01,
            coverage: 0.7,
        },
        true,
    ),
];

fn temp_file(store: &Store, name: &str, text: &str) -> ApiResult<IncomingFile> {
    let upload = store
        .write_temp(text.as_bytes(), u64::MAX)
        .map_err(ApiError::internal)?;
    Ok(IncomingFile {
        name: name.to_owned(),
        upload,
    })
}

/// The advisory lock key of demo seeding (PostgreSQL).
const SEED_LOCK: i64 = 0x5e_ed_de_40;

/// Seeds the demo unless this database already has it; logs the URL and the demo
/// organiser's login (its password is kept in `demo-organiser.txt` in the data directory of
/// the process that seeded).
///
/// # Errors
/// Database or storage errors.
pub async fn seed_once(state: &AppState, url: &str) -> ApiResult<()> {
    let cred_path = state.config.data.data_dir.join("demo-organiser.txt");
    // Replicas that start together on one PostgreSQL seed one after the other: the first
    // seeds, the others find the marker.
    let lock = state.db.advisory_lock(SEED_LOCK).await?;
    if settings::get(&state.db, SEEDED_KEY).await?.is_none() {
        let password = seed(state).await?;
        std::fs::write(
            &cred_path,
            format!("username: {ORGANISER}\npassword: {password}\n"),
        )
        .map_err(ApiError::internal)?;
        settings::set(&state.db, SEEDED_KEY, "1").await?;
    }
    if let Some(conn) = lock {
        let _ = sqlx::Connection::close(conn).await;
    }
    let creds = std::fs::read_to_string(&cred_path).unwrap_or_default();
    let password = creds
        .lines()
        .find_map(|l| l.strip_prefix("password: "))
        .unwrap_or("(see demo-organiser.txt)");
    tracing::info!(
        "demo challenge at {url}/ (API: {url}/api/v1/tracks) — organiser login: {ORGANISER} / {password}"
    );
    Ok(())
}

const OVERVIEW: &str = "\
Robust SLAM in the places where it fails: long corridors and caves without geometry, dark rooms and smoke without texture, \
multi-floor buildings and forests at night. In the style of the **SubT-MRS ICCV'23 SLAM Challenge**, each track scores \
estimated trajectories against hidden ground truth on sequences grouped by the kind of degradation they test.

- **LiDAR-inertial**: geometric degeneracy (corridors, caves), mixed and simulated sequences.
- **Visual-inertial**: darkness, smoke and texture-poor walls.
- **Multi-modal fusion**: any combination of LiDAR, cameras, thermal and IMU.

Register a team, download a track's *sample submission* from its submit page, and upload it to see your row ranked \
within seconds. Every number is computed exactly as [evo](https://github.com/MichaelGrupp/evo) computes it.

This is a demo: the sequences are synthetic and generated by slamboard itself.";

const RULES: &str = "\
1. One account per person; a team may have several members, and each member belongs to one team.
2. Each team may submit **5 times a day (UTC)** and **100 times in all** per track. On tracks whose ground truth is \
hidden, a submission that fails to evaluate counts too; a cancelled one never does.
3. The ranked entry of a team is its best submission (complete entries before incomplete ones, then the track's primary metric).
4. Methods must run causally on the sensor data; no use of the ground truth, no manual correction of trajectories.
5. Give the method's name and, where there is one, the paper and code: they appear on the method's entry page.
6. The organisers may hide an entry that breaks these rules; the team sees that it was hidden.";

const EVALUATION: &str = "\
Each sequence is evaluated on its own, then averaged over the track.

- **ATE**: the RMSE of the translation error after aligning the estimate to the ground truth with SE(3) (Umeyama), \
poses matched by timestamp within 10 ms, exactly as `evo_ape tum GT EST -a`. Lower is better.
- **Rₚ and Rᵣ**: the SubT-MRS robustness metrics. Both trajectories are resampled on a 0.2 s grid; the F1 score of \
the linear (Rₚ) and angular (Rᵣ) velocity errors is taken at ten thresholds and weighted towards the strict ones. \
1 − e⁻¹⁰ (0.99995) is a perfect score; a method that loses track scores low even where its ATE looks good.
- **Incomplete entries** (marked `*`): a missing or failed sequence counts 0 in Rₚ and Rᵣ, and is left out of the ATE \
average. Complete entries rank above incomplete ones.

The leaderboard shows 3 decimals; the ranking uses full precision.";

const SUBMISSION: &str = "\
Upload one zip of `<sequence>.txt` files (TUM: `timestamp tx ty tz qx qy qz qw`, seconds and metres), or the files \
one by one, on the track's submit page or with the command line: \
`SLAMBOARD_TOKEN=... slamboard submit --server URL --track lidar --method NAME --wait results.zip`. \
Files are checked at once (a bad line is named with its number); scoring takes seconds.";

/// The day, from today's UTC midnight, of the demo's final submissions: its timeline says so and
/// its tracks close then.
const FINAL_DAY: i64 = 30;

/// The demo challenge's name, texts, timeline and first announcement (`now` in ms).
async fn seed_challenge(state: &AppState, organiser: i64, now: i64) -> ApiResult<()> {
    let day = 86_400_000;
    let at = |d: i64| crate::clock::rfc3339(crate::clock::utc_day_start(now) + d * day);
    let event = |d: i64, title: &str| crate::challenge::TimelineEvent {
        at: at(d),
        title: title.to_owned(),
    };
    let demo = crate::audit::Actor {
        id: Some(organiser),
        name: "(demo)".into(),
    };
    crate::challenge::update(
        state,
        &demo,
        crate::challenge::ChallengePatch {
            name: Some("slamboard demo: a SubT-MRS-style SLAM challenge".into()),
            overview: Some(OVERVIEW.into()),
            rules: Some(RULES.into()),
            evaluation: Some(EVALUATION.into()),
            submission: Some(SUBMISSION.into()),
            timeline: Some(vec![
                event(-14, "Tracks and sample submissions published"),
                event(-7, "Submissions open"),
                event(FINAL_DAY, "Final submissions"),
                event(37, "Results and awards at the workshop"),
            ]),
            ..Default::default()
        },
    )
    .await?;
    crate::challenge::announce(
        state,
        &demo,
        crate::challenge::NewAnnouncement {
            title: "The demo challenge is open".into(),
            body: "Three tracks, thirteen sequences and five teams are ranked already. \
                   Register, take a track's sample submission and see where it lands."
                .into(),
            track: None,
        },
    )
    .await?;
    Ok(())
}

async fn seed(state: &AppState) -> ApiResult<String> {
    let now = state.now();
    let password = auth::random_secret("demo-")[..21].to_owned();
    let hash = auth::hash_password(&state.hashing, password.clone()).await?;
    let organiser = match users::by_name(&state.db, ORGANISER).await? {
        Some(u) => {
            users::set_organiser(&state.db, u.id, &hash).await?;
            u.id
        }
        None => users::insert(&state.db, ORGANISER, &hash, true, now).await?,
    };
    seed_challenge(state, organiser, now).await?;
    let mut members = Vec::new();
    for (i, (team, ..)) in TEAMS.iter().enumerate() {
        let username = format!("baseline{}", i + 1);
        let hash = auth::hash_password(&state.hashing, auth::random_secret("pw-")).await?;
        let team_id = teams::insert(&state.db, team, &auth::random_secret("inv_"), now).await?;
        let user_id = users::insert(&state.db, &username, &hash, false, now).await?;
        teams::add_member(&state.db, team_id, user_id, now).await?;
        let user = users::by_id(&state.db, user_id)
            .await?
            .ok_or_else(|| ApiError::internal("user just created"))?;
        let team = teams::of_user(&state.db, user_id)
            .await?
            .ok_or_else(|| ApiError::internal("team just joined"))?;
        members.push(TeamMember { user, team });
    }
    let mut seed = 1u64;
    for (track_index, dt) in TRACKS.iter().enumerate() {
        let settings = TrackSettings {
            slug: Some(dt.slug.into()),
            name: Some(dt.name.into()),
            modality: Some(dt.modality.into()),
            description: Some(dt.description.into()),
            // The tracks close with the timeline's "Final submissions" (seed_challenge).
            closes_at: Some(Some(crate::clock::rfc3339(
                crate::clock::utc_day_start(now) + FINAL_DAY * 86_400_000,
            ))),
            ..TrackSettings::default()
        };
        let track = match tracks::by_slug(&state.db, dt.slug).await? {
            Some(t) => t,
            None => {
                create_track(state, &crate::audit::Actor::command_line("demo"), settings).await?
            }
        };
        let mut gts = Vec::new();
        let mut categories = Vec::new();
        for (slug, name, category) in dt.sequences {
            let gt = ground_truth(seed);
            seed += 1;
            let new = NewSequence {
                slug: (*slug).into(),
                name: (*name).into(),
                category: (*category).into(),
                description: String::new(),
                format: Format::Tum,
                gt: temp_file(&state.store, &format!("{slug}_gt.txt"), &tum(&gt))?,
                times: None,
                split: crate::domain::Split::Public,
            };
            add_ground_truth(
                state,
                &crate::audit::Actor::command_line("demo"),
                &track,
                new,
            )
            .await?;
            gts.push((slug, gt));
            categories.push(*category);
        }
        let expected = crate::submissions::expected(state, track.id).await?;
        for (ti, (who, (_, method, sensors, quality, baseline))) in
            members.iter().zip(TEAMS.iter()).enumerate()
        {
            let mut files = Vec::new();
            for (si, (slug, gt)) in gts.iter().enumerate() {
                // The incomplete baseline skips the last sequence of every track and stops
                // at 70% of the others (above the tracks' coverage floor of 50%).
                if quality.coverage < 1.0 && si + 1 == gts.len() {
                    continue;
                }
                let q = quality.harder(difficulty(categories[si], sensors));
                let est = estimate(gt, q, seed * 100 + ti as u64);
                files.push(temp_file(&state.store, &format!("{slug}.txt"), &tum(&est))?);
            }
            let (rules, expected) = (upload::FileRules::from(&track.params()), expected.clone());
            let accepted = tokio::task::spawn_blocking(move || {
                upload::validate_submission(&expected, files, rules)
            })
            .await
            .map_err(ApiError::internal)??;
            let metadata = Metadata {
                method: (*method).into(),
                description: if *baseline {
                    format!("The organisers' baseline: {method} with {sensors}.")
                } else {
                    format!(
                        "{method}: {sensors} odometry by {} (demo entry).",
                        who.team.name
                    )
                },
                sensors: (*sensors).into(),
                odometry_type: match (sensors.contains("LiDAR"), sensors.contains("camera")) {
                    (true, true) => "LiDAR-visual-inertial",
                    (true, false) if sensors.contains("IMU") => "LiDAR-inertial",
                    (true, false) => "LiDAR",
                    (false, _) => "Visual-inertial",
                }
                .into(),
                hardware: "Intel i7-12700, RTX 3080".into(),
                runtime_ms: format!("{}", 20 + 15 * ti),
                cpu_gpu: format!("{}% / {}%", 120 + 40 * ti, 10 * ti),
                ram: format!("{:.1} GB", 1.5 + ti as f64),
                ..Metadata::default()
            };
            let id = crate::submissions::create(
                state,
                who,
                &track,
                &metadata,
                accepted,
                None,
                if *baseline {
                    Role::Baseline
                } else {
                    Role::Entry
                },
            )
            .await?;
            // A history to show: the teams submitted over the past week, the strongest last,
            // so that the progress figures have a leader that changes.
            let hours_ago = (ti as i64 + 1) * 36 + track_index as i64 * 3;
            crate::db::submissions::backdate(&state.db, &id, now - hours_ago * 3_600_000).await?;
        }
        let track_seqs = crate::db::sequences::of_track(&state.db, track.id).await?;
        let sample: Vec<(String, String)> = gts
            .iter()
            .zip(&categories)
            .enumerate()
            .map(|(si, ((slug, gt), category))| {
                let est = estimate(
                    gt,
                    SAMPLE.harder(difficulty(category, "")),
                    7_000 + seed * 10 + si as u64,
                );
                let text = crate::sample::header(&track, &track_seqs, slug, true) + &tum(&est)[..];
                (format!("{slug}.txt"), text)
            })
            .collect();
        crate::sample::store(state, &track.slug, &crate::sample::zip_of(&sample)?).await?;
    }
    tracing::info!(
        "demo seeded: {} tracks, {} teams ({} baselines)",
        TRACKS.len(),
        TEAMS.len(),
        TEAMS.iter().filter(|t| t.4).count()
    );
    Ok(password)
}
