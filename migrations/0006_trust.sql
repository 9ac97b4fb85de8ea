-- Untrusted workers (API.md `GET /v1/workers`, `--verify-fraction`): registered workers'
-- values are checked by re-evaluation on another worker, bit for bit, and a worker caught
-- with a value another did not reproduce is quarantined and everything it produced undone.

-- Each worker's trust ('trusted' for --worker URLs, 'untrusted' for registered ones,
-- 'quarantined' once caught), its checks, and why it was quarantined. Kept across restarts,
-- so a quarantined worker that registers again stays quarantined.
ALTER TABLE workers ADD COLUMN trust TEXT NOT NULL DEFAULT 'untrusted'
    CHECK (trust IN ('trusted', 'untrusted', 'quarantined'));
ALTER TABLE workers ADD COLUMN verified INTEGER NOT NULL DEFAULT 0;
ALTER TABLE workers ADD COLUMN mismatches INTEGER NOT NULL DEFAULT 0;
ALTER TABLE workers ADD COLUMN quarantine_reason TEXT;
UPDATE workers SET trust = 'trusted' WHERE static = 1;

-- Every worker whose answer went into a cached simulation (newline-separated URLs, the
-- first is `worker`): a merged entry holds bands from several, and an undo must find each.
ALTER TABLE simulations ADD COLUMN workers TEXT;
UPDATE simulations SET workers = worker;
-- 1 once the simulation is taken as true: its worker was trusted, or another worker
-- reproduced it bit for bit. An unverified simulation answers no other evaluation before it
-- is checked. Entries stored before this migration are taken as verified.
ALTER TABLE simulations ADD COLUMN verified INTEGER NOT NULL DEFAULT 1;
