-- Filters (SPEC section 6, "Filters"): a job's objective may read several bands.
--
-- jobs.baseline_bits holds one f64 per objective band, in the objective's order (a filter's
-- stop bands, then its pass bands; a band job's one band, as before); the readable
-- `baseline` stays the first band's.

-- A filter job's result: each band's Theta and whether each pass floor holds, as JSON
-- (proto::Term); NULL for a band job and until the job finishes.
ALTER TABLE jobs ADD COLUMN result_terms TEXT;

-- A filter job's row: L of every objective band (same order), exact bits: with the job's
-- baselines they give the stored value by SPEC's formula. NULL for a band job's row (its
-- band_energy is the one band) and for a failed simulation.
ALTER TABLE evaluations ADD COLUMN objective_energies BLOB;
