"""Device links: GRBL serial, Modbus, camera. Opened by URL or an injected transport."""
