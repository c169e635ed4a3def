# An override of docker-compose.yml that runs a design space from a folder
# of this machine instead of one shipped in the image: the folder
# SEEKER_SPACE_DIR (the space file and every file it names) is mounted
# read-only at /opt/seeker/spaces in the seeker's container, and
# SEEKER_SPACE names the file there:
#
#     SEEKER_SPACE_DIR=$PWD/my-study SEEKER_SPACE=/opt/seeker/spaces/space.toml \
#       docker compose -f docker-compose.yml -f deploy/compose-space.yml up -d
#
# Only the seeker reads the space (it sends each worker its candidates), so
# only the seeker mounts it. The files must be readable by the image's uid
# 10001 (mode 0644 in folders of mode 0755 do). tests/tests/compose_cluster.rs
# runs its finer FMTV space this way.
services:
  seeker:
    volumes:
      - ${SEEKER_SPACE_DIR:?set SEEKER_SPACE_DIR to the folder holding the space}:/opt/seeker/spaces:ro
