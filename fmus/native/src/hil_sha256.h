/* SHA-256 (FIPS 180-4) and HMAC-SHA-256 (RFC 2104), C99, no dependencies: the tag of HIL
 * protocol version 2 (docs/hil.md). */
#ifndef HIL_SHA256_H
#define HIL_SHA256_H

#include <stddef.h>
#include <stdint.h>

#define HIL_SHA256_SIZE 32

void hil_sha256(const unsigned char *data, size_t n, unsigned char out[HIL_SHA256_SIZE]);
void hil_hmac_sha256(const unsigned char *key, size_t key_len, const unsigned char *data, size_t n,
                     unsigned char out[HIL_SHA256_SIZE]);

#endif
