"""The visitor kiosk and the operator view: web pages (Starlette, uvicorn, websockets) that
talk to the guide agent over Zenoh with the dialogue's keys (``guide-agent kiosk``)."""
