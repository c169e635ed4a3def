# Local services for development. Today: the PostgreSQL server that the
# database-backed parts of the seeker use when given --db postgres://...
# (the seeker, its workers and the viewer join this file as they land).
services:
  postgres:
    image: postgres:16
    environment:
      POSTGRES_USER: postgres
      POSTGRES_HOST_AUTH_METHOD: trust
      POSTGRES_DB: seeker
    ports:
      - "127.0.0.1:5432:5432"
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U postgres -d seeker"]
      interval: 5s
      timeout: 3s
      retries: 20

volumes:
  pgdata:
