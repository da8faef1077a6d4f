-- Result history: every scoring of a submission is kept. A scoring is one completed
-- evaluation (its outcome, the parameters and evaluator version that produced it, its time);
-- results belong to a scoring. A submission's current results are those of its newest
-- scoring (`submissions.scoring_id`); rescoring adds a scoring instead of deleting results.

CREATE TABLE scorings (
    id                INTEGER PRIMARY KEY,
    submission_id     TEXT    NOT NULL REFERENCES submissions (id),
    status            TEXT    NOT NULL CHECK (status IN ('done', 'failed')),
    error             TEXT,
    params            TEXT    NOT NULL,
    evaluator_version TEXT    NOT NULL,
    created_at        INTEGER NOT NULL
);
CREATE INDEX scorings_by_submission ON scorings (submission_id, id);

ALTER TABLE submissions ADD COLUMN scoring_id INTEGER REFERENCES scorings (id);

-- One scoring for each submission that has results today, with their parameters and time.
INSERT INTO scorings (submission_id, status, error, params, evaluator_version, created_at)
SELECT r.submission_id,
       CASE WHEN s.status = 'failed' THEN 'failed' ELSE 'done' END,
       CASE WHEN s.status = 'failed' THEN s.error END,
       MIN(r.params), MIN(r.evaluator_version), MIN(r.created_at)
FROM results r JOIN submissions s ON s.id = r.submission_id
GROUP BY r.submission_id
ORDER BY MIN(r.created_at), r.submission_id;

UPDATE submissions SET scoring_id = (SELECT g.id FROM scorings g WHERE g.submission_id = submissions.id);

CREATE TABLE results_by_scoring (
    scoring_id        INTEGER NOT NULL REFERENCES scorings (id),
    submission_id     TEXT    NOT NULL REFERENCES submissions (id),
    sequence_id       INTEGER NOT NULL REFERENCES sequences (id),
    status            TEXT    NOT NULL CHECK (status IN ('done', 'failed')),
    error             TEXT,
    ate               REAL,
    r_p               REAL,
    r_r               REAL,
    report            TEXT,
    PRIMARY KEY (scoring_id, sequence_id)
);

INSERT INTO results_by_scoring (scoring_id, submission_id, sequence_id, status, error, ate, r_p, r_r, report)
SELECT g.id, r.submission_id, r.sequence_id, r.status, r.error, r.ate, r.r_p, r.r_r, r.report
FROM results r JOIN scorings g ON g.submission_id = r.submission_id;

DROP TABLE results;
ALTER TABLE results_by_scoring RENAME TO results;
CREATE INDEX results_by_submission ON results (submission_id);
