-- Global and multi-start searches (issue 14): a job runs several searches at once (the
-- screen of binary layouts, Powell polishes or starts), so an evaluation row says which
-- one asked for it and where in that search's own sequence it stands.
--
-- `seq` stays the job's row order without gaps; rows are numbered as they are committed,
-- so concurrent searches interleave there by timing. `(phase, start, step)` is what a
-- replay keys on and does not depend on timing: for a Powell search (a single one, a
-- multi-start one or a polish) `step` counts its objective calls from 0 without gaps; in
-- the screen it is the layout's rank in the screen's deterministic order (rows of a
-- screen cut short may have gaps).
--
-- Rows stored before this migration are a single Powell search: phase 'powell', start 0,
-- step = seq.

ALTER TABLE evaluations ADD COLUMN phase TEXT NOT NULL DEFAULT 'powell'
    CHECK (phase IN ('powell', 'screen', 'polish'));
ALTER TABLE evaluations ADD COLUMN start INTEGER NOT NULL DEFAULT 0 CHECK (start >= 0);
ALTER TABLE evaluations ADD COLUMN step INTEGER NOT NULL DEFAULT 0 CHECK (step >= 0);
UPDATE evaluations SET step = seq;

CREATE UNIQUE INDEX evaluations_search ON evaluations (job_id, phase, start, step);

-- The summary of every phase of a finished global or multi-start job (proto::Phases as
-- JSON; its x and fun are readable copies, the exact result stays in result_x/result_fun).
ALTER TABLE jobs ADD COLUMN result_phases TEXT;
