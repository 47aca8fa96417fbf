-- One PostgreSQL server, two databases: Prefect's (orchestration state) and MLflow's (runs,
-- metrics, parameters). Run once by the postgres image on an empty data volume.
CREATE DATABASE prefect;
CREATE DATABASE mlflow;
