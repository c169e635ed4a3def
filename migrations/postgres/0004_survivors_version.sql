-- A version of the surviving set that every change of it increments, kept by
-- statement-level triggers in the transaction that changes the survivors
-- table (once per statement that inserted or deleted a row; an insert that
-- conflicted and did nothing leaves it alone). The viewer reads it in the
-- same repeatable-read transaction as the survivors, so the version it hands
-- out always names the set it read: a result written before its survivor
-- change can no longer be counted with the old set (issue #17, item 6). A
-- survivor's design and metrics never change once written, so the rows of
-- the survivors table are the whole of the set. Only the coordinator's
-- archive, under its lock, writes survivors, so the one row is not a point
-- of contention.

CREATE TABLE survivors_version (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    v BIGINT NOT NULL
);

INSERT INTO survivors_version (id, v) VALUES (1, 0);

CREATE FUNCTION survivors_version_bump() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    IF TG_OP = 'INSERT' THEN
        UPDATE survivors_version SET v = v + 1 WHERE id = 1 AND EXISTS (SELECT 1 FROM new_rows);
    ELSE
        UPDATE survivors_version SET v = v + 1 WHERE id = 1 AND EXISTS (SELECT 1 FROM old_rows);
    END IF;
    RETURN NULL;
END;
$$;

CREATE TRIGGER survivors_version_insert AFTER INSERT ON survivors
REFERENCING NEW TABLE AS new_rows
FOR EACH STATEMENT EXECUTE FUNCTION survivors_version_bump();

CREATE TRIGGER survivors_version_delete AFTER DELETE ON survivors
REFERENCING OLD TABLE AS old_rows
FOR EACH STATEMENT EXECUTE FUNCTION survivors_version_bump();
