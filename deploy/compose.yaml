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

  # `docker compose --profile replicas up`: two replicas behind HAProxy (deploy/haproxy.cfg)
  # on ports 7879 (tcp://) and 8081 (page and ws://). A client that loses one replica resumes
  # its cut on the other through the balancer.
  cas-a:
    profiles: ["replicas"]
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    volumes:
      - ./models:/models:ro
    restart: unless-stopped
  cas-b:
    profiles: ["replicas"]
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    volumes:
      - ./models:/models:ro
    restart: unless-stopped
  balancer:
    profiles: ["replicas"]
    image: haproxy:2.6
    volumes:
      - ./haproxy.cfg:/usr/local/etc/haproxy/haproxy.cfg:ro
    ports:
      - "7879:7878"
      - "8081:8080"
    depends_on:
      - cas-a
      - cas-b
    restart: unless-stopped
