#!/usr/bin/env bash
# A CA, a router certificate and one agent certificate for deploy/*-tls.json5.
# Usage: deploy/make-certs.sh ROUTER_HOSTNAME [AGENT_NAME]
set -euo pipefail
host=${1:?router hostname}; agent=${2:-agent}
out=$(dirname "$0")/certs; mkdir -p "$out"; cd "$out"
openssl req -x509 -newkey rsa:2048 -nodes -days 825 -keyout ca-key.pem -out ca.pem -subj "/CN=oracle-cell-ca"
for name in router "$agent"; do
  cn=$([ "$name" = router ] && echo "$host" || echo "$name")
  file=$([ "$name" = router ] && echo router || echo agent)
  openssl req -newkey rsa:2048 -nodes -keyout "$file-key.pem" -out "$file.csr" -subj "/CN=$cn"
  printf 'subjectAltName=DNS:%s\n' "$cn" > "$file.ext"
  openssl x509 -req -in "$file.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial -days 825 -out "$file.pem" -extfile "$file.ext"
done
echo "certificates in $out"
