"""FastAPI service: checkpoint inference (POST /predict) and the reports dashboard."""
