-- Campaigns (issue 7): a campaign file (examples/README.md) submitted with
-- `POST /v1/campaigns` or run by `coordinator run CAMPAIGN.toml`, and its fixed evaluations,
-- which until now were JSON files in `DB.fixed/` beside the database (those files are not
-- read any more: run the campaign again to store them here).

-- One campaign per name: submitting a campaign whose name is stored replaces its source
-- (and its entry tables below) instead of creating a second record.
CREATE TABLE campaigns (
    id          TEXT PRIMARY KEY NOT NULL,
    name        TEXT NOT NULL UNIQUE,
    -- The campaign TOML exactly as submitted (the last submission's).
    source      TEXT NOT NULL,
    -- `figure` and `description` of the source, for the views.
    figure      TEXT NOT NULL,
    description TEXT NOT NULL,
    created_at  TEXT NOT NULL,
    -- Time of the last submission.
    updated_at  TEXT NOT NULL
);

CREATE INDEX campaigns_created ON campaigns (created_at);

-- The job each `[[job]]` entry found (by canonical spec) or created at its last submission.
CREATE TABLE campaign_jobs (
    campaign_id TEXT NOT NULL REFERENCES campaigns (id) ON DELETE CASCADE,
    entry       TEXT NOT NULL,
    -- Order in the file, from 0.
    position    INTEGER NOT NULL,
    job_id      TEXT NOT NULL REFERENCES jobs (id),
    PRIMARY KEY (campaign_id, entry)
);

-- One `[[fixed]]` entry: one density vector, no search. A row is 'pending' until the worker
-- answered; its result is written in one statement, so a row is either pending or complete.
-- A stored 'done' row is used again only while its request is the entry's request byte for
-- byte: a changed entry is evaluated again, an unchanged one never.
CREATE TABLE fixed_evaluations (
    campaign_id TEXT NOT NULL REFERENCES campaigns (id) ON DELETE CASCADE,
    entry       TEXT NOT NULL,
    position    INTEGER NOT NULL,
    -- The worker's `POST /v1/evaluate` body (proto::EvaluationRequest JSON: the experiment
    -- with every default filled in, the densities, the five stripes, spectrum true).
    request     TEXT NOT NULL,
    status      TEXT NOT NULL CHECK (status IN ('pending', 'done', 'failed')),
    -- The worker's response (proto::EvaluationResponse JSON, spectrum grid included) when done.
    response    TEXT,
    -- The worker that answered.
    worker      TEXT,
    -- Why it failed (status 'failed').
    error       TEXT,
    created_at  TEXT NOT NULL,
    updated_at  TEXT NOT NULL,
    PRIMARY KEY (campaign_id, entry),
    CHECK ((status = 'done') = (response IS NOT NULL))
);

CREATE INDEX fixed_evaluations_status ON fixed_evaluations (status);
