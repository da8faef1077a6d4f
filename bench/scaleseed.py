"""Seeds a challenge of a given size straight into a SQLite database, the way `bench/load.py`
seeds its 1,000 entries: teams, users, done submissions with their finished jobs, one scoring
each and their per-sequence results, not scored by the evaluator. Standard library only."""
import hashlib, math, random, sqlite3, time


def seed(db_path, track_id, seq_ids, submissions, teams, seed=7):
    """`submissions` done submissions of `teams` teams (round robin, created over the last
    30 days) on track `track_id`, with results on `seq_ids`: each team has a skill, each
    sequence a difficulty, each submission a spread around its team's skill; 2 % of the
    sequences failed. Returns the ids of the teams' users (for tokens)."""
    rng = random.Random(seed)
    db = sqlite3.connect(db_path, timeout=60)
    now = int(time.time() * 1000)
    difficulty = [rng.uniform(0.05, 3.0) for _ in seq_ids]
    skill = [math.exp(rng.gauss(0, 0.6)) for _ in range(teams)]
    users = []
    with db:
        for i in range(teams):
            team = db.execute("INSERT INTO teams (name, invite_code, created_at) VALUES (?, ?, ?)", (f"Team {i:05d}", f"inv{i}", now)).lastrowid
            user = db.execute("INSERT INTO users (username, password_hash, created_at) VALUES (?, 'x', ?)", (f"seed{i:05d}", now)).lastrowid
            db.execute("INSERT INTO team_members (team_id, user_id, joined_at) VALUES (?, ?, ?)", (team, user, now))
            users.append((team, user))
        first_scoring = (db.execute("SELECT COALESCE(MAX(id), 0) FROM scorings").fetchone()[0]) + 1
        subs, scorings, results, links = [], [], [], []
        for n in range(submissions):
            t = n % teams
            team, user = users[t]
            sid = hashlib.sha1(f"{seed}-{n}".encode()).hexdigest()[:24]
            created = now - 30 * 86_400_000 + n * (30 * 86_400_000 // max(1, submissions))
            subs.append((sid, track_id, team, user, f"Method {t} v{n // teams}", f"Run {n} of team {t}", created, created + 60_000))
            scoring = first_scoring + n
            scorings.append((scoring, sid, created + 60_000))
            links.append((scoring, sid))
            spread = math.exp(rng.gauss(0, 0.25))
            for q, d in zip(seq_ids, difficulty):
                if rng.random() < 0.02:
                    results.append((scoring, sid, q, "failed", "the estimate covers less than half of the ground truth", None, None, None))
                    continue
                ate = d * skill[t] * spread * math.exp(rng.gauss(0, 0.15)) * 0.1
                r_p = math.exp(-ate / d) * rng.uniform(0.9, 1.0)
                r_r = math.exp(-ate / (2 * d)) * rng.uniform(0.9, 1.0)
                results.append((scoring, sid, q, "done", None, ate, r_p, r_r))
        db.executemany("INSERT INTO submissions (id, track_id, team_id, user_id, method, description, status, created_at, finished_at) VALUES (?, ?, ?, ?, ?, ?, 'done', ?, ?)", subs)
        db.executemany("INSERT INTO scorings (id, submission_id, status, params, evaluator_version, created_at) VALUES (?, ?, 'done', '{}', 'seed', ?)", scorings)
        db.executemany("UPDATE submissions SET scoring_id = ? WHERE id = ?", links)
        db.executemany("INSERT INTO jobs (submission_id, state, attempts, enqueued_at, started_at, finished_at) VALUES (?, 'done', 1, ?, ?, ?)",
                       [(sid, c - 60_000, c - 30_000, c) for (_, sid, c) in scorings])
        db.executemany("INSERT INTO results (scoring_id, submission_id, sequence_id, status, error, ate, r_p, r_r) VALUES (?, ?, ?, ?, ?, ?, ?, ?)", results)
    db.close()
    return users


def attach_files(db_path, track_id, model_id):
    """Gives every submission of the track without files the files of submission `model_id`
    (a real upload: the store is content-addressed, so they share its blobs)."""
    db = sqlite3.connect(db_path, timeout=60)
    with db:
        db.execute("INSERT INTO submission_files (submission_id, sequence_id, file_name, format, sha256) "
                   "SELECT s.id, f.sequence_id, f.file_name, f.format, f.sha256 FROM submissions s, submission_files f "
                   "WHERE f.submission_id = ? AND s.track_id = ? AND s.id != ? "
                   "AND NOT EXISTS (SELECT 1 FROM submission_files g WHERE g.submission_id = s.id)", (model_id, track_id, model_id))
    db.close()
