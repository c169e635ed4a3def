# An override of docker-compose.yml for a machine with no image registry: the
# services run the images deploy/local-images.sh builds (a debootstrapped
# Debian base, the Seeker binaries cargo built, Debian's PostgreSQL) instead
# of the official postgres image and a build from source. Everything else,
# the commands above all, stays the compose file's own:
#
#     deploy/local-images.sh target/release deploy/local-images.env
#     docker compose --env-file deploy/local-images.env \
#       -f docker-compose.yml -f deploy/compose-local.yml up -d --no-build
#
# The variables are required, so a missing env file is an error rather than
# a pull of an image that does not exist.
services:
  postgres:
    image: ${SEEKER_POSTGRES_IMAGE:?run deploy/local-images.sh and pass its env file}
    pull_policy: never
  seeker:
    image: ${SEEKER_IMAGE:?run deploy/local-images.sh and pass its env file}
    pull_policy: never
  worker:
    image: ${SEEKER_IMAGE:?run deploy/local-images.sh and pass its env file}
    pull_policy: never
