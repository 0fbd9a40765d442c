services:
  cas-server:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    ports:
      - "7878:7878"
      - "8080:8080"
    volumes:
      - ./models:/models:ro
    healthcheck:
      test: ["CMD-SHELL", "exec 3<>/dev/tcp/127.0.0.1/8080 && printf 'GET /healthz HTTP/1.0\\r\\n\\r\\n' >&3 && grep -q ok <&3"]
      interval: 10s
    restart: unless-stopped
