-- A version of the surviving set that every change of it increments, kept by
-- triggers in the transaction that changes the survivors table. The viewer
-- reads it in the same read transaction as the survivors, so the version it
-- hands out always names the set it read: a result written before its
-- survivor change can no longer be counted with the old set (issue #17,
-- item 6). A survivor's design and metrics never change once written, so
-- the rows of the survivors table are the whole of the set.

CREATE TABLE survivors_version (
    id INTEGER PRIMARY KEY CHECK (id = 1),
    v INTEGER NOT NULL
);

INSERT INTO survivors_version (id, v) VALUES (1, 0);

CREATE TRIGGER survivors_version_insert AFTER INSERT ON survivors
BEGIN
    UPDATE survivors_version SET v = v + 1 WHERE id = 1;
END;

CREATE TRIGGER survivors_version_delete AFTER DELETE ON survivors
BEGIN
    UPDATE survivors_version SET v = v + 1 WHERE id = 1;
END;
