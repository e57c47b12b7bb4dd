"""The planning service (FastAPI) and its web page; arrives with issue 5."""
