/* Escaping of log messages for the host's fmi2CallbackLogger (FMI 2.0 section 2.1.5).
 *
 * '#' is the logger's escape character: "#r12#" names the Real variable with value reference
 * 12 and a literal '#' must be written "##" (hosts built on the FMI Library expand both).  A
 * literal '%' is doubled too, because hosts may treat the message as a printf format.  Shared
 * by loader.c and bridge.c, so every message the wrapper sends is escaped the same way. */
#ifndef MAGLEV_FMI_LOG_ESCAPE_H
#define MAGLEV_FMI_LOG_ESCAPE_H

#include <stddef.h>

/* Write text escaped into out (size bytes, always terminated; a message that does not fit is
 * cut before a character whose escape would not fit).  Returns the length written. */
static inline size_t fmi_log_escape(const char *text, char *out, size_t size) {
    size_t j = 0;
    if (size == 0) return 0;
    for (size_t i = 0; text[i] != '\0'; i++) {
        int twice = text[i] == '%' || text[i] == '#';
        if (j + 1 + (size_t)twice >= size) break;
        if (twice) out[j++] = text[i];
        out[j++] = text[i];
    }
    out[j] = '\0';
    return j;
}

/* The size of the buffer fmi_log_escape needs for text (every character doubled at worst). */
static inline size_t fmi_log_escaped_size(const char *text) {
    size_t n = 0;
    for (size_t i = 0; text[i] != '\0'; i++) n += (text[i] == '%' || text[i] == '#') ? 2 : 1;
    return n + 1;
}

#endif
